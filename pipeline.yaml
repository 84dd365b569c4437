# Primary Hydra config of the DDE repair stage (Lévy 2003, Dual Domain Extrapolation).
# Every value can be overridden on the command line:  dde-pipeline input=scan.ply fill.min_angle_deg=25
defaults:
  - dataset: single        # configs/dataset/     single (input=) | folder (a multirun over a folder's meshes)
  - cleanup: default       # configs/cleanup/   Open3D mesh repair
  - blend: none            # configs/blend/     join fragments across thin gaps: none | auto | manual
  - holes: default         # configs/holes/     which boundary loops are holes to fill
  - charts: auto           # configs/charts/    auto | global | per_hole
  - fill: default          # configs/fill/      parameter-space triangulation (steps 3-4)
  - optimize: newton       # configs/optimize/  MES minimization (step 5): newton | bfgs | sqp
  - extrapolate: none      # configs/extrapolate/ border extrapolation: none | offset | polygon
  - smooth: none           # configs/smooth/      low-pass filter keeping the parameterization: none | region
  - metrics: default       # configs/metrics/
  - save: ply              # configs/save/      output format
  - _self_

input: ???                 # the mesh to repair: PLY, OBJ, OFF or STL
output_dir: outputs/${stem:${oc.select:input,null}}/${now:%Y-%m-%d_%H-%M-%S}  # run directory
debug: false               # print tracebacks with errors
resume: false              # multirun: skip the inputs whose run directory already holds a successful report

# the stage chain, in the order in which the data flows (stages/<name>.py)
chain: [load, cleanup, blend, holes, charts, dde, merge, extrapolate, smooth, metrics, save]  # override: chain=[load,cleanup,holes,smooth,metrics,save] (not "stages": Hydra would read the stages/ package as a config group)

hydra:
  run:
    dir: ${output_dir}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${stem:${oc.select:input,null}}
  job:
    chdir: false
report_html: true          # write report.html (pictures embedded; matplotlib, headless)
