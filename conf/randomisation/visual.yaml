# Visual randomisation (rendered frames: videos, pixel observations): per episode, light
# colour and position, camera position, geom colours, and the frame's contrast.
name: visual
visual:
  light_diffuse: {field: light_diffuse, range: [0.6, 1.4]}
  light_pos: {field: light_pos, range: [-0.5, 0.5], mode: add}
  cam_pos: {field: cam_pos, range: [-0.05, 0.05], mode: add}
  geom_rgba: {field: geom_rgba, range: [0.7, 1.0]}
  contrast: [0.8, 1.2]
