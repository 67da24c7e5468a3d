# Shared by the command-line test scripts (tests/pipeline/cli_test.sh, tests/sim/mocap_cli_test.sh):
# pass/fail counters and expect_error. Source it after setting $bin (the actionfarm binary) and
# $work (the script's scratch folder).
pass=0
failed=0
ok() { pass=$((pass + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*"; }

# expect_error CODE NEEDLE ARGS...: exit code CODE, one stderr line containing NEEDLE, no new files.
expect_error() {
  local code="$1" needle="$2"
  shift 2
  local before after err rc
  before=$(find "$work" -type f | sort)
  "$bin" "$@" >"$work/.out" 2>"$work/.err"
  rc=$?
  err=$(cat "$work/.err")
  rm -f "$work/.out" "$work/.err"
  after=$(find "$work" -type f | sort)
  [ "$rc" = "$code" ] || { bad "'$*' exited $rc, expected $code ($err)"; return; }
  [ "$(printf '%s\n' "$err" | wc -l)" = 1 ] || { bad "'$*' printed more than one line: $err"; return; }
  case "$err" in *"$needle"*) ;; *) bad "'$*' error lacks '$needle': $err"; return ;; esac
  [ "$before" = "$after" ] || { bad "'$*' left files behind: $after"; return; }
  ok
}
