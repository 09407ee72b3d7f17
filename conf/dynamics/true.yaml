# The env's own dynamics, known exactly: a planner (algo=lqr|ilqr) predicts with the MuJoCo
# simulator itself (gymnasium's MuJoCo envs: one env step = frame_skip mj_steps, ctrl held) or with
# Pendulum-v1's equations; other envs have no known model (an error says so). Learned models:
# dynamics=ensemble|mlp (algo=pets). (The name is quoted: unquoted, YAML reads a bool.)
defaults:
  - /schema/dynamics/true@_here_
  - _self_

name: "true"
