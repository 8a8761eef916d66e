"""A ur_rtde control script left behind by a crashed client is never commanded by our driver.

Run by run.sh against ur-emulator on its own loopback address (standard ports), with the
emulated cell's files written by `ur-emulator --write-cell $EMULATOR_CELL`:

    foreign_script.py HOST EXPERIMENTS_BINARY POLICY_DIR

1. A child process opens ur_rtde's `RTDEControlInterface` with the upper register range, which
   uploads ur_rtde's own control script; it sends a `moveL` to the pose the arm is at, which
   leaves that pose in `input_double_register_24..29`, and is then killed with SIGKILL. Its
   script runs on, idling with `output_int_register_24` at 1, as ours does when ready; to it,
   command word 1 (our move) is a `moveJ` to those stale doubles taken as joint angles.
2. Our driver (`experiments robot --host`) plays one episode of the test fixture's policy.
3. The emulator's record of program runs (Dashboard `emulator programs`) must show that the
   foreign script received no command word and no target after its client died, that it was
   replaced by our program, that the TCP had not moved when ours started, and that ours was
   then commanded.

Prints one line per check; the last line is the plain 'N passed, N failed' summary.
"""

import json
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile

HOST, EXPERIMENTS, POLICY = sys.argv[1:4]
CELL = os.environ["EMULATOR_CELL"]
passed = 0
failed = 0

CHILD = """
import sys, time
import rtde_control, rtde_receive
C = rtde_control.RTDEControlInterface
c = C(sys.argv[1], -1.0, C.Flags.FLAG_UPLOAD_SCRIPT | C.Flags.FLAG_UPPER_RANGE_REGISTERS)
r = rtde_receive.RTDEReceiveInterface(sys.argv[1])
ok = c.moveL(r.getActualTCPPose(), 0.1, 0.5)
print("READY" if c.isProgramRunning() and ok else "NOT READY", flush=True)
time.sleep(600)
"""


def check(name, ok, detail=""):
    global passed, failed
    if ok:
        passed += 1
        print(f"ok   {name} {detail}")
    else:
        failed += 1
        print(f"FAIL {name} {detail}")


def dashboard(cmd):
    """One Dashboard command on a fresh connection; returns the reply line."""
    with socket.create_connection((HOST, 29999), timeout=5) as s:
        f = s.makefile("rwb")
        f.readline()  # the greeting
        f.write(cmd.encode() + b"\n")
        f.flush()
        return f.readline().decode().strip()


def finish():
    print(f"{passed} passed, {failed} failed")
    sys.exit(1 if failed else 0)


# --- 1. ur_rtde's control script, its client killed hard.
child = subprocess.Popen([sys.executable, "-c", CHILD, HOST], stdout=subprocess.PIPE, text=True)
ready, _, _ = select.select([child.stdout], [], [], 30)
line = child.stdout.readline().strip() if ready else "(no answer in 30 s)"
os.kill(child.pid, signal.SIGKILL)
child.wait()
check("ur_rtde uploaded its script and ran a moveL", line == "READY", line)
check("its client was killed with SIGKILL", child.returncode == -signal.SIGKILL, str(child.returncode))
runs = json.loads(dashboard("emulator programs"))
foreign = runs[-1] if runs else {}
check(
    "ur_rtde's script runs on without its client",
    foreign.get("name") == "rtde_control"
    and foreign.get("ended") is None
    and dashboard("running") == "Program running: true",
    json.dumps(foreign),
)
if failed:
    finish()
pose = json.loads(dashboard("emulator status"))["tcp_pose"]

# --- 2. Our driver, one episode of the fixture policy, on the cell's files. The track is the
# emulated cell's with limits ten times the cautious ones (inside the cell's safety file), so
# that the episode takes seconds.
with open(os.path.join(CELL, "track.json")) as f:
    track = json.load(f)
track["limits"] = {"speed": 0.5, "accel": 5.0, "stop_decel": 20.0}
with tempfile.TemporaryDirectory() as tmp:
    track_path = os.path.join(tmp, "track.json")
    with open(track_path, "w") as f:
        json.dump(track, f)
    args = [EXPERIMENTS, "robot", "--policy", POLICY, "--host", HOST, "--track", track_path,
            "--safety", os.path.join(CELL, "safety.json"), "--episodes", "1", "--out", os.path.join(tmp, "out")]
    try:
        env = dict(os.environ, RUST_BACKTRACE="0", RUST_LIB_BACKTRACE="0")
        run = subprocess.run(args, capture_output=True, text=True, timeout=60, env=env)
        rc, out, err = run.returncode, run.stdout, run.stderr
    except subprocess.TimeoutExpired as e:
        rc, out, err = "timeout (60 s)", e.stdout or "", e.stderr or ""
        out, err = [x.decode() if isinstance(x, bytes) else x for x in (out, err)]
summary = {}
for l in reversed(out.splitlines()):
    if l.startswith("{"):
        summary = json.loads(l)
        break
check("the driver played its episode", rc == 0 and summary.get("completed") == 1,
      f"rc {rc}, completed {summary.get('completed')}, steps {summary.get('steps')}")
check("the driver warned that the running program is not ours", "is not ours" in err)

# --- 3. What the foreign script received, from the emulator's record.
runs = json.loads(dashboard("emulator programs"))
i = next((k for k, r in enumerate(runs) if r["started_s"] == foreign["started_s"]), None)
after = runs[i] if i is not None else {}
new = [(t, w) for t, w in after.get("commands", []) if (t, w) not in map(tuple, foreign["commands"])]
check("no command word reached the foreign script after its client died", not new,
      f"new commands (time, word): {new}; before the kill: {foreign['commands']}")
check("no target register of the foreign script was written after its client died",
      after.get("target_writes") == foreign["target_writes"],
      f"{foreign['target_writes']} -> {after.get('target_writes')}")
check("the foreign script was replaced by a new program", after.get("ended") == "replaced by a new program",
      str(after.get("ended")))
ours = runs[i + 1] if i is not None and i + 1 < len(runs) else {}
moved = max((abs(a - b) for a, b in zip(ours.get("tcp_at_start", []), pose)), default=float("inf"))
check("the next program is ours", ours.get("name") == "finger_cart", str(ours.get("name")))
check("the TCP had not moved when ours started", moved < 1e-9, f"max |Δpose| {moved:.3g}")
check("our program was commanded", len(ours.get("commands", [])) > 0, f"{len(ours.get('commands', []))} command words")
if failed:
    print("== driver stderr (tail)")
    print("\n".join(err.splitlines()[-30:]))
finish()
