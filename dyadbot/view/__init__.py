"""`dyadbot view`: look at motion in a web browser.

The page (served by viser, its web client shipped in viser's wheel: nothing is fetched from
the network) shows both people as SMPL-X stick figures, both robots as the MuJoCo scene's
geometry posed from the trajectory, a timeline with play/pause and scrubbing, the
conversation's sound in sync, who is speaking, camera presets and the selected robot's
joint curves against its limits (docs/viewer.md).

Modules, one job each:
- `inputs`: what FILE… on the command line means (motion, trajectory, sound, a run folder)
- `audio`: the sound track for the page, and the browser-side code that keeps it in sync
- `timeline`: the play/pause/seek clock the server steps
- `stage`: the 3D scene (robot geometry, people, labels) and posing it at a time
- `cameras`: camera presets from the MuJoCo scene's cameras
- `curves`: joint curves against limits (uPlot charts in the side panel)
- `server`: the viser server, its panel, and the loop that plays the timeline
- `export`: a standalone HTML file (viser's recorded scene and static client)
- `live`: the page for `dyadbot live --web`

viser is an optional extra (`pip install 'dyadbot[view]'`); nothing here imports it until a
viewer is made (`extra.require_viser`).
"""
