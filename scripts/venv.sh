# Sourced by demo.sh and test.sh: create .venv if needed and install dyadbot into it.
# DYADBOT_EXTRAS selects extras (e.g. "dev,train"). The install is repeated only when
# pyproject.toml changed since the last one.
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "creating .venv" >&2
  "$python" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi
extras="${DYADBOT_EXTRAS:-}"
# The reachy extra builds PyGObject (cairo and gobject-introspection headers) and imports
# GStreamer typelibs; without those system packages it is left out and its tests skip.
reachy_libs() {  # (no pipeline: callers run with pipefail)
  pkg-config --exists cairo gobject-introspection-1.0 2>/dev/null || return 1
  local f
  for f in /usr/lib/*/girepository-1.0/Gst-1.0.typelib /usr/lib/girepository-1.0/Gst-1.0.typelib; do
    [ -e "$f" ] && return 0
  done
  return 1
}
case ",$extras," in
  *,reachy,*)
    if ! reachy_libs; then
      echo "note: leaving out the reachy extra: it needs the system packages pkg-config libcairo2-dev" \
           "libgirepository1.0-dev gir1.2-gstreamer-1.0 gir1.2-gst-plugins-base-1.0 (docs/reachy-mini.md);" \
           "the Reachy Mini tests will skip" >&2
      extras="$(echo ",$extras," | sed 's/,reachy,/,/; s/^,//; s/,$//')"
    fi ;;
esac
stamp=".venv/.dyadbot-installed${extras:+-${extras//,/-}}"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  case ",$extras," in
    *,train,*)
      # Pin torch first: an unpinned resolve may pick a newer CUDA build of several GB.
      if ! .venv/bin/python -c "import torch" 2>/dev/null; then
        echo "installing torch 2.13.0 into .venv" >&2
        .venv/bin/python -m pip install -q "torch==2.13.0"
      fi ;;
  esac
  echo "installing dyadbot${extras:+[$extras]} into .venv" >&2
  if ! .venv/bin/python -m pip install -q -e ".${extras:+[$extras]}"; then
    case ",$extras," in
      *,reachy,*)  # an optional vendor SDK must not stop the rest of the suite
        extras="$(echo ",$extras," | sed 's/,reachy,/,/; s/^,//; s/,$//')"
        stamp=".venv/.dyadbot-installed${extras:+-${extras//,/-}}"
        echo "note: installing the reachy extra failed; installing dyadbot${extras:+[$extras]}" \
             "without it (the Reachy Mini tests will skip)" >&2
        .venv/bin/python -m pip install -q -e ".${extras:+[$extras]}" ;;
      *) echo "error: installing dyadbot${extras:+[$extras]} failed" >&2; exit 1 ;;
    esac
  fi
  touch "$stamp"
fi
