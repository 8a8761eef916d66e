"""Third-party client check: SDU Robotics' ur_rtde (PyPI `ur-rtde`) against ur-emulator.

Run by run.sh, which starts the emulator on its own loopback address with the standard ports
(ur_rtde's RTDE classes take no port argument). Exits non-zero on the first failed check and
prints one line per check; the last line is the plain 'N passed, N failed' summary.
"""

import sys
import time

import dashboard_client
import rtde_control
import rtde_io
import rtde_receive

HOST = sys.argv[1] if len(sys.argv) > 1 else "127.0.0.2"
# `cb3`: the emulator claims a CB3 controller (3.x): 125 Hz, no remote-control query.
CB3 = len(sys.argv) > 2 and sys.argv[2] == "cb3"
passed = 0
failed = 0


def check(name, ok, detail=""):
    global passed, failed
    if ok:
        passed += 1
        print(f"ok   {name} {detail}")
    else:
        failed += 1
        print(f"FAIL {name} {detail}")


def close(a, b, tol):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


# --- RTDEReceiveInterface streaming the four fields the issue names (500 Hz at 5.11).
fields = ["timestamp", "actual_q", "actual_TCP_pose", "robot_mode", "safety_mode"]
r = rtde_receive.RTDEReceiveInterface(HOST, -1.0, fields)
check("receive connected", r.isConnected())
q = r.getActualQ()
pose = r.getActualTCPPose()
check("actual_q has 6 joints", len(q) == 6, str(q))
check("actual_TCP_pose has 6 numbers", len(pose) == 6, str(pose))
check("robot_mode RUNNING", r.getRobotMode() == 7, str(r.getRobotMode()))
check("safety_mode NORMAL", r.getSafetyMode() == 1, str(r.getSafetyMode()))
t0 = r.getTimestamp()
time.sleep(0.5)
t1 = r.getTimestamp()
check("timestamp plausible and advancing", t0 > 40.0 and 0.3 < t1 - t0 < 0.7, f"{t0:.3f} -> {t1:.3f}")

# --- RTDEControlInterface: uploads its control script, then moveL, speedL, stopL.
t = time.time()
c = rtde_control.RTDEControlInterface(HOST)
check("control interface up (script uploaded and running)", c.isConnected() and c.isProgramRunning(),
      f"{time.time() - t:.2f} s")
start = r.getActualTCPPose()
target = list(start)
target[1] += 0.01
ok = c.moveL(target, 0.1, 0.5)
time.sleep(0.05)
after = r.getActualTCPPose()
check("moveL returns True", ok is True)
check("moveL reaches its target", close(after, target, 1e-4), f"{after}")
q_after = r.getActualQ()
check("joints moved with the TCP", not close(q_after, q, 1e-6), f"{q_after}")

ok = c.speedL([0.0, 0.02, 0.0, 0.0, 0.0, 0.0], 0.5, 0.0)
check("speedL accepted", ok is True or ok is None, str(ok))
time.sleep(0.3)
moving = r.getActualTCPPose()
check("speedL moves the TCP along +y", moving[1] > after[1] + 0.002, f"{after[1]:.4f} -> {moving[1]:.4f}")
res = c.stopL(0.5)
check("stopL returns", res is None or res is True, str(res))
time.sleep(0.2)
p1 = r.getActualTCPPose()
time.sleep(0.1)
p2 = r.getActualTCPPose()
check("stopL stops the TCP", close(p1, p2, 1e-6), f"{p1[1]:.6f} vs {p2[1]:.6f}")

c.stopScript()
time.sleep(0.1)
check("stopScript ends the program", not c.isProgramRunning())
c.disconnect()
r.disconnect()

# --- RTDEIOInterface (input recipes, data without START) and DashboardClient.
io = rtde_io.RTDEIOInterface(HOST)
check("io setInputIntRegister", io.setInputIntRegister(18, 7) is True)
check("io setStandardDigitalOut", io.setStandardDigitalOut(0, True) is True)
check("io setSpeedSlider", io.setSpeedSlider(0.5) is True)
io.disconnect()
d = dashboard_client.DashboardClient(HOST)
d.connect()
check("dashboard robotmode", "RUNNING" in d.robotmode(), d.robotmode())
if CB3:
    check("dashboard has no remote-control query on CB3", not d.isInRemoteControl())
else:
    check("dashboard remote control", d.isInRemoteControl())
d.loadURP("/programs/push.urp")
d.play()
check("dashboard play", d.running())
d.stop()
check("dashboard stop", not d.running())
d.disconnect()

print(f"{passed} passed, {failed} failed")
sys.exit(1 if failed else 0)
