#!/usr/bin/env bash
# The README's results tables, re-made from scratch: convergence in both modes, the paper's
# switches one at a time (kinematic), the preset, and the self-collision restart's effect on
# random behaviour. Every run is an ordinary run directory under OUT (default runs/readme);
# re-running resumes. The 20 + 20 battery is scripts/paper_battery.py.
#
#   bash scripts/readme_results.sh [OUT]
set -euo pipefail
OUT=${1:-runs/readme}
MJ=${MJGOALS:-mjgoals}
mkdir -p "$OUT"
sweep() {  # name, then sweep options
  local name=$1; shift
  $MJ sweep --out "$OUT/$name" --no-progress "$@" >"$OUT/$name.log" 2>&1 \
    || { echo "sweep $name failed: see $OUT/$name.log"; return 1; }
  echo "$name done"
}
sweep conv_kinematic --seeds 10 --mode kinematic
sweep conv_physics --seeds 10 --mode physics
sweep conv_physics_contact --seeds 4 --mode physics --set touch.model=contact
# the paper's switches, one at a time (kinematic, 2 seeds, 1,000,000 timesteps at most)
sweep sw_none --seeds 2 --mode kinematic
sweep sw_reservoir --seeds 2 --mode kinematic --set motor_controller.reservoir_size=150
sweep sw_rectify --seeds 2 --mode kinematic --set motor_controller.readout_rectify=true
sweep sw_mix --seeds 2 --mode kinematic --set motor_controller.mix_weight=competence
sweep sw_scale --seeds 2 --mode kinematic --set motor_controller.command_scale=pi
sweep sw_target_rate --seeds 2 --mode kinematic --set motor_controller.target_rate=competence
sweep sw_noise --seeds 2 --mode kinematic --set motor_controller.noise=cosine
sweep sw_som_rule --seeds 2 --mode kinematic --set goal_generator.learning_rule=paper
sweep sw_input --seeds 2 --mode kinematic --set goal_generator.input_change=first_difference
sweep sw_readout --seeds 2 --mode kinematic --set motor_controller.readout_learn_start=0 \
  --set motor_controller.readout_stop_competence=inf
sweep sw_posture_reached --seeds 2 --mode kinematic --set motor_controller.posture_memory=reached
sweep sw_no_restart --seeds 2 --mode kinematic --set motor_controller.collision_restart=false
sweep sw_preset --seeds 4 --mode kinematic --preset paper
# random behaviour with and without the restart at self-collision
$MJ run --random --mode kinematic --timesteps 300000 --seed 0 --out "$OUT/random_restart" \
  --no-progress >/dev/null 2>&1 || $MJ run --resume "$OUT/random_restart" --no-progress >/dev/null
$MJ run --random --mode kinematic --timesteps 300000 --seed 0 --out "$OUT/random_no_restart" \
  --set motor_controller.collision_restart=false --no-progress >/dev/null 2>&1 \
  || $MJ run --resume "$OUT/random_no_restart" --no-progress >/dev/null
echo "all done: $OUT"
