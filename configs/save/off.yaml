# Output mesh (stages/save.py): <input stem><suffix>.<format> in the run directory
format: "off"         # quoted: YAML 1.1 reads a bare off as false
suffix: _dde
ascii: false
write_colors: true
write_normals: true
write_texture: true      # obj: a textured input is written with its texture coordinates, MTL and images (other formats drop them)
