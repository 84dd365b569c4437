# One mesh: dde-pipeline input=<mesh>
kind: single
