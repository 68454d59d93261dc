# Step reporting shared by scripts/demo.sh and scripts/test.sh (sourced, not run): one line per
# step as it starts, a heartbeat every 30 s while a long step is silent off a terminal, and a
# closing summary with each step's time. A script declares its plan first:
#   steps_plan demo "what the script does" "step one" "step two" ...
#   step 1; ...; step 2; ...; steps_done "closing lines"...
# With O3DSIM_DRY_RUN=1, steps_plan prints the plan and exits 0 without running any step.

_steps_name=""
_steps_plan=()
_steps_secs=()
_steps_cur=0
_steps_t0=0
_steps_started=0
_steps_finished=0

# Microseconds since the epoch (bash 5's EPOCHREALTIME; whole seconds before that).
_steps_now_us() {
  if [[ -n ${EPOCHREALTIME:-} ]]; then
    local t=${EPOCHREALTIME/[.,]/}
    echo "$((10#$t))"
  else
    echo "$(($(date +%s) * 1000000))"
  fi
}

# "1.2 s" or "3 min 04 s" from microseconds.
_steps_fmt() {
  local us=$1
  if ((us < 60000000)); then
    printf '%d.%d s' $((us / 1000000)) $((us / 100000 % 10))
  else
    printf '%d min %02d s' $((us / 60000000)) $((us / 1000000 % 60))
  fi
}

# steps_plan NAME SUMMARY STEP... : prints the first line at once, and the plan; exits on a dry run.
steps_plan() {
  _steps_name=$1
  local summary=$2
  shift 2
  _steps_plan=("$@")
  _steps_t0=$(_steps_now_us)
  echo "$_steps_name: $summary, in ${#_steps_plan[@]} steps:"
  local i
  for i in "${!_steps_plan[@]}"; do
    echo "  $((i + 1)). ${_steps_plan[$i]}"
  done
  if [[ ${O3DSIM_DRY_RUN:-} == 1 ]]; then
    echo "$_steps_name: dry run (O3DSIM_DRY_RUN=1): nothing was run"
    exit 0
  fi
  trap '_steps_on_exit $?' EXIT
}

# Closes the running step (records its time).
_steps_close() {
  if ((_steps_cur > 0)); then
    _steps_secs[_steps_cur - 1]=$(($(_steps_now_us) - _steps_started))
  fi
}

# step N [DETAIL]: starts step N of the plan; DETAIL (a path, a package) goes on the same line.
step() {
  _steps_close
  _steps_cur=$1
  _steps_started=$(_steps_now_us)
  local detail=${2:+: $2}
  echo
  echo "[$_steps_name $_steps_cur/${#_steps_plan[@]}] ${_steps_plan[$_steps_cur - 1]}$detail"
}

# with_heartbeat CMD...: runs CMD; off a terminal (CI, a pipe) prints a line every 30 s
# (O3DSIM_HEARTBEAT_S) meanwhile, so a long build or test run is never silent for longer.
# Returns CMD's status.
with_heartbeat() {
  if [[ -t 1 && -t 2 ]]; then
    "$@"
    return
  fi
  local every=${O3DSIM_HEARTBEAT_S:-30} rc=0
  local start=$SECONDS last=$SECONDS
  "$@" &
  local pid=$!
  while kill -0 "$pid" 2>/dev/null; do
    sleep 0.25
    if ((SECONDS - last >= every)) && kill -0 "$pid" 2>/dev/null; then
      last=$SECONDS
      echo "   ... [$_steps_name $_steps_cur/${#_steps_plan[@]}] still running after $((SECONDS - start)) s" >&2
    fi
  done
  wait "$pid" || rc=$?
  return "$rc"
}

# steps_done LINE...: closes the last step and prints the summary (step times, then LINEs).
steps_done() {
  _steps_close
  _steps_finished=1
  echo
  echo "== $_steps_name: done in $(_steps_fmt $(($(_steps_now_us) - _steps_t0))) =="
  local i w=0
  for i in "${!_steps_plan[@]}"; do
    if ((${#_steps_plan[$i]} > w)); then w=${#_steps_plan[$i]}; fi
  done
  for i in "${!_steps_plan[@]}"; do
    if [[ -n ${_steps_secs[$i]:-} ]]; then
      printf '  %2d. %-*s %12s\n' $((i + 1)) "$w" "${_steps_plan[$i]}" "$(_steps_fmt "${_steps_secs[$i]}")"
    fi
  done
  local line
  for line in "$@"; do
    echo "$line"
  done
}

# On an early exit: which step failed, after how long.
_steps_on_exit() {
  local rc=$1
  if ((rc != 0 && _steps_finished == 0 && _steps_cur > 0)); then
    _steps_close
    echo >&2
    echo "$_steps_name: step $_steps_cur/${#_steps_plan[@]} (${_steps_plan[$_steps_cur - 1]}) failed" \
      "(exit status $rc) after $(_steps_fmt "${_steps_secs[$_steps_cur - 1]}")" >&2
  fi
}
