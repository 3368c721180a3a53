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
  .venv/bin/python -m pip install -q -e ".${extras:+[$extras]}"
  touch "$stamp"
fi
