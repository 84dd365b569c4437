# Every mesh of a folder, as a Hydra multirun: dde-pipeline -m dataset=folder dataset.path=<dir>
# (the CLI lists the files and sweeps input= over them; other overrides sweep too, e.g. optimize=newton,sqp)
kind: folder
path: ???                      # the folder
glob: "*.ply;*.obj;*.off;*.stl" # file name patterns, separated by ';'
recursive: false               # also the sub-folders
