#!/usr/bin/env bash
# Main job: the whole graph headless. sim_node, foveation_node and grasp_node
# run as separate rclpy processes (ROS 2 Jazzy, Jazzy's default middleware);
# N trials of goal "red" -> foveate -> grasp -> lift are driven by
# eval_combined; the run is recorded to a rosbag2 bag (eyehand_record). Trains
# the models first when they are missing. Everything goes to runs/<time>/ (node
# logs, bag, combined.json, report.html); every process started here is stopped on exit,
# error or Ctrl-C. A node that dies is named (exit code or signal, log tail),
# the trials done are still summarised, and the exit code is non-zero (also if no trial ran).
#
#   bash scripts/run_graph.sh [--trials N] [--seed S] [--robot-seed R] [--num-objects K]
#                             [--storage mcap|sqlite3] [--no-bag | --bag-without-images] [--view [--view-port P]]
#
# --robot-seed: the simulated robot (sim_node's robot_seed): the seed of a true robot (default 0: the
# imperfect robot of seed 0) or 'ideal' (the nominal model). A true robot's models are data/robot_R/ (the
# commands' defaults): the foveation controller trained on that robot's sensor data (train_foveation
# --robot-seed R, fast sensor mode), the eye-arm model on the gaze that controller reaches there
# (train_grasp --robot-seed R: the learned gaze and the other defaults). The ideal robot's are data/graph/
# (reduced training on the nominal model, the paper's analytic gaze).
#
# --view also starts eyehand_viz: the live view over the Foxglove WebSocket protocol
# (ws://localhost:8765 by default; open viz/eyehand_layout.json in Foxglove).
#
# Environment: EYEHAND_FOVEATION_MODEL, EYEHAND_GRASP_MODEL (model files;
# default data/graph/*.npz; EYEHAND_DATA_DIR replaces data/, also for the
# training data), EYEHAND_PHYSICS_RATE_HZ (sim_node physics steps per
# wall-clock second, 240 = real time), EYEHAND_RUNS_DIR (instead of runs/),
# ROS_DOMAIN_ID (on a shared machine pick a free domain), ROS_AUTOMATIC_DISCOVERY_RANGE.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

trials=3 seed=0 robot_seed=0 num_objects=0 storage=mcap bag=1 images=1 view=0 view_port=8765
while [ $# -gt 0 ]; do
  case "$1" in
    --trials) trials="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --robot-seed) robot_seed="$2"; shift 2 ;;
    --num-objects) num_objects="$2"; shift 2 ;;
    --storage) storage="$2"; shift 2 ;;
    --no-bag) bag=0; shift ;;
    --bag-without-images) images=0; shift ;;
    --view) view=1; shift ;;
    --view-port) view_port="$2"; shift 2 ;;
    -h|--help) sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "run_graph: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$trials" in ''|*[!0-9]*|0) echo "run_graph: --trials must be a number >= 1, got '$trials'" >&2; exit 2 ;; esac
case "$robot_seed" in ideal) ;; ''|*[!0-9]*) echo "run_graph: --robot-seed must be 'ideal' or a number >= 0, got '$robot_seed'" >&2; exit 2 ;; esac

bash "$root/scripts/setup.sh" || exit 1
bin="$root/.venv/bin"
export PYTHONUNBUFFERED=1

models="${EYEHAND_DATA_DIR:-$root/data}/robot_$robot_seed"
[ "$robot_seed" = ideal ] && models="${EYEHAND_DATA_DIR:-$root/data}/graph"
fov_model="${EYEHAND_FOVEATION_MODEL:-$models/foveation_controller.npz}"
grasp_model="${EYEHAND_GRASP_MODEL:-$models/eye_arm_model.npz}"
run_dir="${EYEHAND_RUNS_DIR:-$root/runs}/$(date -u +%Y%m%d-%H%M%S)"
mkdir -p "$run_dir" "$(dirname "$fov_model")" "$(dirname "$grasp_model")"
echo "run_graph: rclpy on $("$bin/python" -c 'import rclpy; print(rclpy.get_rmw_implementation_identifier())' 2>/dev/null || echo '?'), domain ${ROS_DOMAIN_ID:-0}, run folder $run_dir" >&2

# A true robot: the commands' defaults (the paper's scale, 1-2 min for the foveation controller and
# 10-15 min for the eye-arm model's 4,069 learned-gaze patterns on 2 cores). The ideal robot: the reduced
# training of the nominal model of the earlier results (a few minutes).
if [ "$robot_seed" = ideal ]; then
  fov_training=(--geometric --movements 200000 --epochs 3000)
  grasp_training=(--robot-seed ideal --gaze analytic --camera foveated --shape-redness absolute --shape-values sums --second-solution stored --units 160)
else
  fov_training=(--robot-seed "$robot_seed")
  grasp_training=(--robot-seed "$robot_seed" --foveation-model "$fov_model")
fi
if [ ! -f "$fov_model" ]; then
  echo "run_graph: no foveation controller at $fov_model: training one (robot $robot_seed)" >&2
  "$bin/train_foveation" --seed 0 "${fov_training[@]}" --output "$fov_model" || exit 1
fi
if [ ! -f "$grasp_model" ]; then
  echo "run_graph: no eye-arm model at $grasp_model: training one (robot $robot_seed; collecting its patterns takes a while the first time)" >&2
  "$bin/train_grasp" --patterns 4069 --seed 0 "${grasp_training[@]}" --model "$grasp_model" || exit 1
fi

names=() pids=() eval_pid=
cleanup() {
  trap - EXIT INT TERM
  local i pid
  # TERM, not INT: a background job of a script starts with SIGINT ignored
  [ -n "${eval_pid:-}" ] && kill -TERM "$eval_pid" 2>/dev/null
  for pid in "${pids[@]}"; do kill -TERM -- "-$pid" 2>/dev/null; done
  for i in $(seq 100); do
    local alive=0
    for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  for pid in "${pids[@]}"; do kill -KILL -- "-$pid" 2>/dev/null; done
  wait 2>/dev/null
}
trap cleanup EXIT
interrupted() {
  echo "run_graph: interrupted" >&2
  cleanup
  cat "$run_dir/eval_combined.out" 2>/dev/null
  echo "run_graph: partial results $run_dir/combined.json, node logs in $run_dir"
  exit 130
}
trap interrupted INT TERM

start() {  # name, then its command line; own process group, log in the run folder
  local name="$1"; shift
  setsid "$@" >"$run_dir/$name.log" 2>&1 &
  names+=("$name") pids+=("$!")
}

# sim_node is the clock: it publishes /clock, the other nodes run on it
common=(--ros-args -p use_sim_time:=true)
start sim_node "$bin/sim_node" --ros-args -p "physics_rate_hz:=${EYEHAND_PHYSICS_RATE_HZ:-240.0}" \
  -p scene_state_rate_hz:=10.0 -p "robot_seed:=$robot_seed"
start foveation_node "$bin/foveation_node" "${common[@]}" -p "model_path:=$fov_model" -p centre_region:=0.0025
start grasp_node "$bin/grasp_node" "${common[@]}" -p "model_path:=$grasp_model"
if [ "$bag" = 1 ]; then
  # every topic of the interface contract (eyehand_common.interfaces); --bag-without-images leaves the images out
  without_images=()
  [ "$images" = 1 ] || without_images=(--exclude-topic-types sensor_msgs/msg/Image)
  start eyehand_record "$bin/eyehand_record" --output "$run_dir/bag" --storage "$storage" --use-sim-time --no-progress \
    --all-known "${without_images[@]}"
fi
if [ "$view" = 1 ]; then
  start eyehand_viz "$bin/eyehand_viz" --ros-args -p "port:=$view_port"
  echo "run_graph: live view on ws://localhost:$view_port (Foxglove: open connection, then import viz/eyehand_layout.json)" >&2
fi

node_died() {  # names the first node that is gone, how it ended and the end of its log
  local i rc how
  for i in "${!pids[@]}"; do
    if ! kill -0 "${pids[$i]}" 2>/dev/null; then
      wait "${pids[$i]}" 2>/dev/null
      rc=$?
      if [ "$rc" -gt 128 ] && [ "$rc" -lt 160 ]; then
        how="killed by signal $((rc - 128)) (SIG$(kill -l $((rc - 128))))"
      else
        how="exit code $rc"
      fi
      echo "run_graph: ${names[$i]} died ($how); its log, $run_dir/${names[$i]}.log, ends with:" >&2
      tail -n 15 "$run_dir/${names[$i]}.log" >&2
      return 0
    fi
  done
  return 1
}

recorded=()
[ "$bag" = 1 ] && recorded=(--recorded)
"$bin/eval_combined" --trials "$trials" --seed "$seed" --robot-seed "$robot_seed" --num-objects "$num_objects" "${recorded[@]}" \
  --json "$run_dir/combined.json" >"$run_dir/eval_combined.out" &
eval_pid=$!
died=0
while kill -0 "$eval_pid" 2>/dev/null; do
  if node_died; then
    died=1
    echo "run_graph: stopping eval_combined; its summary of the trials done follows" >&2
    kill -TERM "$eval_pid" 2>/dev/null
    break
  fi
  sleep 1
done
wait "$eval_pid"
eval_rc=$?
cat "$run_dir/eval_combined.out"

ran=$("$bin/python" -c 'import json, sys; print(json.load(open(sys.argv[1]))["trials"])' "$run_dir/combined.json" 2>/dev/null || echo 0)
[ "$died" = 0 ] && node_died && died=1
cleanup
if [ "$bag" = 1 ]; then
  recorded_line=$(grep -a 'eyehand_record: [0-9]* messages' "$run_dir/eyehand_record.log" 2>/dev/null | tail -n 1)
  echo "run_graph: bag $run_dir/bag ($storage; open with ros2 bag info, or mcap + mcap-ros2-support)"
  [ -n "$recorded_line" ] && echo "run_graph: recorded ${recorded_line#eyehand_record: }"
fi
echo "run_graph: results $run_dir/combined.json, node logs in $run_dir"
# the paper's figures from this run (a failed report is said, the exit code stays the trials')
if [ "$ran" != 0 ]; then
  if "$bin/eyehand_report" "$run_dir" >"$run_dir/eyehand_report.log" 2>&1; then
    echo "run_graph: report $run_dir/report.html"
  else
    echo "run_graph: no report: $(tail -n 1 "$run_dir/eyehand_report.log") (full output in $run_dir/eyehand_report.log)" >&2
  fi
fi
if [ "$died" = 1 ]; then echo "run_graph: failed: a node died" >&2; exit 1; fi
if [ "$ran" = 0 ]; then echo "run_graph: failed: no trial ran (eval_combined exit code $eval_rc)" >&2; exit 1; fi
exit "$eval_rc"
