"""The README's "module on another machine" recipe, run with the remote module in its own network namespace.

Run by ``test_remote_recipe.py`` as ``unshare -rn python -m tests.integration.remote_netns STATE_DIR``:
inside a private user and network namespace (nothing of the host's network is touched) it links this
namespace to a second one with a veth pair (10.77.0.1 here, 10.77.0.2 there), starts
``cogmap up compose/secure.toml --tls-host 10.77.0.1 --listen tls/0.0.0.0:7449`` here (as the README), hands the
planner over with ``cogmap down secure --service planner`` and runs
``python -m services.planner --connect tls/10.77.0.1:7449 --root-ca CA --user planner`` (password by
environment) in the second namespace, which can reach the router only over the veth link. It prints
one JSON line: whether the remote planner came up and decided on a mission sent by the operator.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from runtime.bus import ZenohBus
from runtime.security import OPERATOR, read_credentials
from runtime.zconfig import ZenohSettings
from schemas.mission import Mission, MissionKind
from schemas.planner import Decision

REPO = Path(__file__).resolve().parents[2]
ROUTER_IP, REMOTE_IP, TLS_PORT = "10.77.0.1", "10.77.0.2", 7449
SERVICES = {"simulator", "perception", "belief", "planner", "motion"}


def sh(*argv: str) -> None:
    subprocess.run(list(argv), check=True)


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return False


def main(state: Path) -> dict[str, object]:
    env = {**os.environ, "COGMAP_STATE_DIR": str(state)}
    sh("ip", "link", "set", "lo", "up")
    sh("ip", "link", "add", "va", "type", "veth", "peer", "name", "vb")
    sh("ip", "addr", "add", f"{ROUTER_IP}/24", "dev", "va")
    sh("ip", "link", "set", "va", "up")
    up = subprocess.Popen([sys.executable, "-m", "cli.main", "up", "compose/secure.toml", "--tls-host", ROUTER_IP,
                           "--listen", f"tls/0.0.0.0:{TLS_PORT}"], cwd=REPO, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    remote = None
    result: dict[str, object] = {"remote_alive": False, "remote_decided": False}
    try:
        state_file = state / "secure.json"
        assert wait_for(lambda: state_file.exists(), 60), "cogmap up did not start"
        ps = json.loads(subprocess.run([sys.executable, "-m", "cli.main", "ps", "--json"], cwd=REPO, env=env,
                                       capture_output=True, text=True, check=True).stdout)[0]
        creds = read_credentials(Path(ps["users_file"]))
        operator = ZenohSettings(mode="client", connect=[ps["endpoint"]], user=OPERATOR,
                                 password=creds.password(OPERATOR))
        with ZenohBus.open(operator, robot_id="tb3") as bus:
            assert wait_for(lambda: SERVICES <= bus.alive_services(), 90), "the services did not come up"
            subprocess.run([sys.executable, "-m", "cli.main", "down", "secure", "--service", "planner"], cwd=REPO,
                           env=env, check=True, capture_output=True, timeout=60)
            inner = (f"while ! ip link show vb >/dev/null 2>&1; do sleep 0.05; done; ip link set lo up; "
                     f"ip addr add {REMOTE_IP}/24 dev vb; ip link set vb up; "
                     f"exec {sys.executable} -m services.planner --connect tls/{ROUTER_IP}:{TLS_PORT} "
                     f"--root-ca {ps['ca_certificate']} --user planner")
            remote = subprocess.Popen(["unshare", "-n", "sh", "-c", inner], cwd=REPO,
                                      env={**env, "COGMAP_ZENOH_PASSWORD": creds.password("planner")},
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(0.2)
            sh("ip", "link", "set", "vb", "netns", str(remote.pid))
            result["remote_alive"] = wait_for(lambda: "planner" in bus.alive_services(), 60)
            decisions: list[Decision] = []
            sub = bus.subscribe(Decision, decisions.append, lambda k, e: None)
            bus.publish(Mission(mission_id=1, kind=MissionKind.EXPLORE))
            result["remote_decided"] = wait_for(lambda: bool(decisions), 90)
            sub.undeclare()
    finally:
        if remote is not None:
            remote.terminate()
            remote.wait(10)
        up.send_signal(signal.SIGINT)
        up.wait(30)
    return result


if __name__ == "__main__":
    sys.stdout.write(json.dumps(main(Path(sys.argv[1]))) + "\n")
