#!/usr/bin/env python3
"""docker/compose.yaml without Docker: the file is valid and names only what exists, and the same
topology runs as separate processes on loopback with the same commands, arguments and site file
as the compose services. Mapped, and only these: the image's /opt/agvd/bin/ to build/bin/ and
/opt/agvd/ to the repository, the host name `world` to 127.0.0.1, the ports to free ones (the
world's base port and agvd's port, shifted alike in the site file), the data volume to a
temporary directory. Then: missions from the load generator complete across the process
boundaries; stopping the world takes the vehicles offline and pauses the mission under way;
starting it again brings them back and the mission resumes and completes.

Usage: compose_topology_test.py BUILD_BIN_DIR
"""
import http.client
import json
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import yaml

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import Agvd, call, check, wait_for  # noqa: E402

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BIN = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else os.path.join(REPO, "build", "bin")
COMPOSE = os.path.join(REPO, "docker", "compose.yaml")
# What a poll of agvd may meet while the world restarts (and an answer without the field asked for).
HICCUPS = (OSError, http.client.HTTPException, ValueError, KeyError, TypeError)


def to_repo(path):
    """The image's paths in the repository: /opt/agvd/bin/X is the build, /opt/agvd/Y the sources."""
    if path.startswith("/opt/agvd/bin/"):
        return os.path.join(BIN, path[len("/opt/agvd/bin/"):])
    if path.startswith("/opt/agvd/"):
        return os.path.join(REPO, path[len("/opt/agvd/"):])
    return path


def arg(cmd, flag):
    return cmd[cmd.index(flag) + 1]


def with_arg(cmd, flag, value):
    out = list(cmd)
    out[out.index(flag) + 1] = value
    return out


_PORTS = random.Random()
_HANDED_OUT = set()  # the ports of one run never overlap: none is bound until its service starts


def ephemeral_range():
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            low, high = (int(x) for x in f.read().split())
        return low, high
    except (OSError, ValueError):
        return 32768, 60999


def free_ports(n):
    """A base port with n free consecutive ports after it, below the kernel's ephemeral range:
    while the world is down, agvd's drivers reconnect to its ports, and a connect's own source
    port (drawn from that range) can be one of them (even connected to itself), so that the
    world, started again, could not listen there."""
    low, _ = ephemeral_range()
    for _ in range(200):
        base = _PORTS.randrange(10000, max(10001, low - n - 1))
        if any(p in _HANDED_OUT for p in range(base, base + n)):
            continue
        try:
            socks = []
            for p in range(base, base + n):
                s = socket.socket()
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("127.0.0.1", p))
                socks.append(s)
            for s in socks:
                s.close()
            _HANDED_OUT.update(range(base, base + n))
            return base
        except OSError:
            for s in socks:
                s.close()
    raise RuntimeError("no free ports")


class Proc:
    """A service as a process; its output kept for the failure report."""

    def __init__(self, name, cmd, env=None):
        self.name, self.lines = name, []
        self.p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  env={**os.environ, **(env or {})})
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line.rstrip())

    def wait_line(self, pattern, timeout):
        deadline = time.time() + timeout
        while time.time() < deadline:
            for line in self.lines:
                m = re.search(pattern, line)
                if m:
                    return m
            if self.p.poll() is not None:
                break
            time.sleep(0.1)
        raise RuntimeError(f"{self.name}: no line matching {pattern!r}:\n" + "\n".join(self.lines[-30:]))

    def stop(self):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()


def static_checks(compose):
    r = subprocess.run(["docker-compose", "-f", COMPOSE, "config", "-q"], capture_output=True, text=True)
    check("docker-compose config parses docker/compose.yaml", r.returncode == 0, r.stderr)
    services = compose["services"]
    check("services world, agvd and wms", {"world", "agvd", "wms"} <= set(services), str(list(services)))
    build = services["world"]["build"]
    dockerfile = os.path.join(os.path.dirname(COMPOSE), build["context"], build["dockerfile"])
    check("the Dockerfile it names exists", os.path.isfile(dockerfile), dockerfile)
    text = open(dockerfile).read()
    check("Dockerfile: multi-stage on bookworm", text.count("FROM debian:bookworm") == 2 and " AS build" in text)
    check("Dockerfile: builds with the bootstrap's packages", "bootstrap.sh --build-only" in text)
    check("Dockerfile: non-root, a data volume, a health check on /healthz",
          "USER agv" in text and "VOLUME /var/lib/agvd" in text and "HEALTHCHECK" in text and "/healthz" in text)
    for src in re.findall(r"^COPY (?!--from)(\S+) ", text, re.M):
        check(f"Dockerfile COPY source exists: {src}", os.path.exists(os.path.join(REPO, src)))
    images = {s.get("image") for s in services.values()}
    check("one image for every service", len(images) == 1, str(images))
    for name, s in services.items():
        cmd = s["command"]
        exe = to_repo(cmd[0]) if cmd[0].startswith("/") else shutil.which(cmd[0])
        check(f"{name}: its program exists ({cmd[0]})", exe and os.path.exists(exe), str(exe))
        for a in cmd[1:]:
            if a.startswith("/opt/agvd/"):
                check(f"{name}: the file it names exists ({a})", os.path.exists(to_repo(a)))
        check(f"{name}: a restart policy", s.get("restart") in ("always", "unless-stopped", "on-failure"))
    agvd = services["agvd"]
    check("agvd publishes the port it listens on", agvd["ports"] == [f"{arg(agvd['command'], '--port')}:{arg(agvd['command'], '--port')}"],
          str(agvd["ports"]))
    check("the database on a named volume", any(v.startswith("agvd-data:/var/lib/agvd") for v in agvd["volumes"]) and
          "agvd-data" in compose.get("volumes", {}) and arg(agvd["command"], "--data-dir") == "/var/lib/agvd")
    world_site = to_repo(arg(services["world"]["command"], "--site"))
    agvd_site = to_repo(arg(agvd["command"], "--config"))
    check("world and agvd read the same site file", world_site == agvd_site)
    site = json.load(open(agvd_site))
    base = int(arg(services["world"]["command"], "--base-port"))
    check("two or more vehicles", len(site["vehicles"]) >= 2)
    for i, v in enumerate(site["vehicles"]):
        want = {"lms151": base + 3 * i, "nav200": base + 3 * i + 1, "motor": base + 3 * i + 2}
        for dev, port in want.items():
            check(f"{v['name']}: {dev} at world:{port}", v["devices"][dev] == f"tcp://world:{port}", v["devices"][dev])
    check("the site's map exists", os.path.isfile(os.path.join(os.path.dirname(agvd_site), site["map"])))
    wms = services["wms"]
    check("wms: a rate flag, the agvd service by name", "--rate" in wms["command"] and
          arg(wms["command"], "--url") == f"http://agvd:{arg(agvd['command'], '--port')}")
    # The VDA 5050 topology: a broker, a vehicle service per vehicle of the site, agvd-vda.
    for name in ["mqtt", "agvd-vda"] + [f"vehicle-{i + 1}" for i in range(len(site["vehicles"]))]:
        check(f"{name}: in the vda5050 profile", name in services and services[name].get("profiles") == ["vda5050"], name)
    conf = to_repo(arg(services["mqtt"]["command"], "-c"))
    check("mqtt: its broker listens on 1883", "listener 1883" in open(conf).read())
    vda_site = json.load(open(to_repo(arg(services["agvd-vda"]["command"], "--config"))))
    check("agvd-vda: every vehicle of its site over VDA 5050", all(v.get("interface") == "vda5050" for v in vda_site["vehicles"]))
    for i, v in enumerate(site["vehicles"]):
        cmd = services[f"vehicle-{i + 1}"]["command"]
        check(f"vehicle-{i + 1}: agv-vehicle for {v['name']} on the world's site and the mqtt service",
              arg(cmd, "--vehicle") == v["name"] and to_repo(arg(cmd, "--site")) == world_site and
              arg(cmd, "--broker") == "tcp://mqtt:1883" and
              any(x["serialNumber"] == arg(cmd, "--serial") and x["manufacturer"] == arg(cmd, "--manufacturer")
                  for x in vda_site["vehicles"]), " ".join(cmd))
        check(f"vehicle-{i + 1}: positions on agvd-vda's map",
              arg(cmd, "--map-id") == os.path.splitext(os.path.basename(arg(services["agvd-vda"]["command"], "--config")))[0])
    check("agvd-vda: the same broker", arg(services["agvd-vda"]["command"], "--broker") == "tcp://mqtt:1883")
    return site, base


def missions_complete(agvd, key, missions, what):
    """Sends a mission per (vehicle, station), waits for them to end; checks that all completed."""
    ids = []
    for vehicle, station in missions:
        _, _, m = agvd.call("POST", "/api/v1/missions", key=key, body={"station": station, "vehicleId": vehicle})
        ids.append(m.get("id"))
    done = wait_for(lambda: all(agvd.call("GET", f"/api/v1/missions/{i}", key=key)[2]["state"] in ("completed", "failed")
                                for i in ids), 180, ignore=HICCUPS)
    finals = [agvd.call("GET", f"/api/v1/missions/{i}", key=key)[2] for i in ids]
    check(what, bool(done) and all(f["state"] == "completed" for f in finals),
          json.dumps([{"vehicle": f.get("vehicleId"), "state": f["state"], "reasons": [e["reason"] for e in f.get("events", [])]}
                      for f in finals])[:1500])


def run_vda5050(services, site_file, tmp, procs):
    """The vda5050 profile on loopback: mqtt, every vehicle-N, agvd-vda; missions completed."""
    port = free_ports(1)
    conf = os.path.join(tmp, "mosquitto.conf")
    text = open(to_repo(arg(services["mqtt"]["command"], "-c"))).read()
    open(conf, "w").write(text.replace("listener 1883 0.0.0.0", f"listener {port} 127.0.0.1"))
    broker = f"tcp://127.0.0.1:{port}"
    mqtt = Proc("mqtt", with_arg([to_repo(a) for a in services["mqtt"]["command"]], "-c", conf))
    procs.append(mqtt)
    wait_for(lambda: socket.create_connection(("127.0.0.1", port), 1).close() or True, 10, ignore=(OSError,))
    for name in sorted(n for n in services if n.startswith("vehicle-")):
        cmd = [to_repo(a) for a in services[name]["command"]]
        procs.append(Proc(name, with_arg(with_arg(cmd, "--site", site_file), "--broker", broker)))
    vda_cmd = [to_repo(a) for a in services["agvd-vda"]["command"]]
    vda_site_path = to_repo(arg(services["agvd-vda"]["command"], "--config"))
    vda_site = json.load(open(vda_site_path))
    vda_site["map"] = os.path.join(os.path.dirname(vda_site_path), vda_site["map"])
    vda_file = os.path.join(tmp, "site-vda5050.json")
    json.dump(vda_site, open(vda_file, "w"))
    vda_cmd = with_arg(with_arg(vda_cmd, "--config", vda_file), "--broker", broker)
    vda_cmd = with_arg(with_arg(with_arg(vda_cmd, "--port", str(free_ports(1))), "--bind", "127.0.0.1"),
                       "--data-dir", os.path.join(tmp, "data-vda"))
    agvd = Agvd(vda_cmd[0], None, vda_cmd[1:], sim=False, port=None)
    try:
        key = wait_for(lambda: open(os.path.join(tmp, "data-vda", "admin.key")).read().strip(), 10, ignore=HICCUPS)
        up = wait_for(lambda: all(v["state"] == "idle" and v["localization"]["localized"]
                                  for v in agvd.call("GET", "/api/v1/vehicles", key=key)[2]["items"]), 60, ignore=HICCUPS)
        check("vda5050 profile: agvd-vda sees every vehicle service idle and localised over MQTT", bool(up),
              str(agvd.call("GET", "/api/v1/vehicles", key=key)[2])[:800])
        missions_complete(agvd, key, (("agv-1", "B-east"), ("agv-2", "dock-east")),
                          "vda5050 profile: the missions complete across agvd-vda, the broker, the vehicle services and the world")
    finally:
        try:
            agvd.stop()
        except RuntimeError as e:
            print(str(e)[:300], flush=True)
            print(agvd.output(20))
    run_mixed(vda_cmd[0], site_file, vda_site, broker, tmp, procs)


def run_mixed(agvd_bin, site_file, vda_site, broker, tmp, procs):
    """Local and VDA 5050 vehicles in one site: agv-1 by its devices (its agv-vehicle stopped: one
    client per device), agv-2 still its agv-vehicle over MQTT; one agvd, one fleet."""
    for p in procs:
        if p.name == "vehicle-1":
            p.stop()
    local = {v["name"]: v for v in json.load(open(site_file))["vehicles"]}
    mixed = json.loads(json.dumps(vda_site))
    mixed["description"] = "agv-1 by its devices, agv-2 a VDA 5050 vehicle"
    mixed["vehicles"] = [local["agv-1"]] + [v for v in vda_site["vehicles"] if v["name"] != "agv-1"]
    os.makedirs(os.path.join(tmp, "mixed"))
    mixed_file = os.path.join(tmp, "mixed", "site-vda5050.json")  # the map id agv-2 reports
    json.dump(mixed, open(mixed_file, "w"))
    data = os.path.join(tmp, "data-mixed")
    agvd = Agvd(agvd_bin, None, ["--config", mixed_file, "--broker", broker, "--port", str(free_ports(1)), "--bind", "127.0.0.1",
                             "--data-dir", data], sim=False, port=None)
    try:
        key = wait_for(lambda: open(os.path.join(data, "admin.key")).read().strip(), 10, ignore=HICCUPS)
        vehicles = lambda: {v["id"]: v for v in agvd.call("GET", "/api/v1/vehicles", key=key)[2]["items"]}
        up = wait_for(lambda: all(v["state"] == "idle" and v["localization"]["localized"] for v in vehicles().values()), 60,
                      ignore=HICCUPS)
        vs = vehicles()
        check("mixed site: agv-1 by its devices and agv-2 over MQTT, both idle and localised in one agvd",
              bool(up) and set(vs) == {"agv-1", "agv-2"} and vs["agv-1"]["links"]["lms151"] == "up",
              json.dumps({k: {"state": v["state"], "links": v.get("links")} for k, v in vs.items()})[:800])
        missions_complete(agvd, key, (("agv-1", "A-west"), ("agv-2", "A-east")),
                          "mixed site: a mission of each kind of vehicle completes under one fleet and traffic control")
    finally:
        try:
            agvd.stop()
        except RuntimeError as e:
            print(str(e)[:300], flush=True)
            print(agvd.output(20))


def main():
    compose = yaml.safe_load(open(COMPOSE))
    site, base = static_checks(compose)
    services = compose["services"]
    tmp = tempfile.mkdtemp(prefix="agvd-compose-")
    procs, agvd = [], None
    try:
        # The site file with `world` as 127.0.0.1 and the ports shifted to free ones; the map by
        # its absolute path (the copy lives elsewhere).
        new_base = free_ports(3 * len(site["vehicles"]))
        shift = new_base - base
        site_dir = os.path.dirname(to_repo(arg(services["agvd"]["command"], "--config")))
        local = json.loads(json.dumps(site))
        local["map"] = os.path.join(site_dir, site["map"])
        for v in local["vehicles"]:
            for dev, uri in v["devices"].items():
                host, port = uri[len("tcp://"):].split(":")
                v["devices"][dev] = f"tcp://{'127.0.0.1' if host == 'world' else host}:{int(port) + shift}"
        site_file = os.path.join(tmp, "site.json")
        json.dump(local, open(site_file, "w"))
        agvd_port = free_ports(1)

        world_cmd = [to_repo(a) for a in services["world"]["command"]]
        world_cmd = with_arg(with_arg(with_arg(world_cmd, "--site", site_file), "--base-port", str(new_base)), "--bind", "127.0.0.1")
        agvd_cmd = [to_repo(a) for a in services["agvd"]["command"]]
        agvd_cmd = with_arg(agvd_cmd, "--config", site_file)
        agvd_cmd = with_arg(with_arg(with_arg(agvd_cmd, "--port", str(agvd_port)), "--bind", "127.0.0.1"),
                            "--data-dir", os.path.join(tmp, "data"))

        world = Proc("world", world_cmd)
        procs.append(world)
        world.wait_line(r"^ready$", 30)
        agvd = Agvd(agvd_cmd[0], None, agvd_cmd[1:], sim=False, port=None)  # the command as compose has it
        url = agvd.url
        key_file = os.path.join(tmp, "data", "admin.key")
        key = wait_for(lambda: open(key_file).read().strip(), 10, ignore=HICCUPS)
        check("agvd wrote its admin key", bool(key))
        up = wait_for(lambda: all(v["state"] == "idle" and v["localization"]["localized"]
                                  for v in agvd.call("GET", "/api/v1/vehicles", key=key)[2]["items"]), 40, ignore=HICCUPS)
        check("agvd connected to the world's devices over TCP: vehicles idle and localized", bool(up),
              str(agvd.call("GET", "/api/v1/vehicles", key=key)[2]))

        # The load generator, as the wms service runs it (a faster rate, a count, the URL mapped).
        wms_cmd = [to_repo(a) if a.startswith("/opt/") else a for a in services["wms"]["command"]]
        wms_cmd = with_arg(with_arg(wms_cmd, "--url", url), "--key-file", key_file)
        wms_cmd = with_arg(wms_cmd, "--rate", "20") + ["--count", "3", "--stations", "A-west,B-west,B-east"]
        wms = Proc("wms", wms_cmd)
        procs.append(wms)
        line = wms.wait_line(r'^\{.*"event": "summary".*\}$', 240).group(0)
        s = json.loads(line)
        check("the load generator's missions complete across the process boundaries",
              s["created"] == 3 and s["completed"] == 3 and s["errors"] == 0, line)
        check("every event of the load generator is one JSON line", all(json.loads(l) for l in wms.lines))

        # A mission under way when the world goes away.
        status, _, m = agvd.call("POST", "/api/v1/missions", key=key, body={"station": "A-east", "vehicleId": "agv-2"})
        check("a mission for the world restart", status == 201, str(m))
        moving = wait_for(lambda: agvd.call("GET", f"/api/v1/missions/{m['id']}", key=key)[2]["state"] == "active" and
                          agvd.call("GET", "/api/v1/vehicles/agv-2", key=key)[2]["speed"] > 0.2, 60, ignore=HICCUPS)
        check("the mission is active, the vehicle moving", bool(moving))
        world.stop()
        offline = wait_for(lambda: all(v["state"] == "offline" for v in agvd.call("GET", "/api/v1/vehicles", key=key)[2]["items"]),
                           20, ignore=HICCUPS)
        check("world stopped: every vehicle offline", bool(offline), str(agvd.call("GET", "/api/v1/vehicles", key=key)[2]))
        paused = wait_for(lambda: agvd.call("GET", f"/api/v1/missions/{m['id']}", key=key)[2]["state"] == "paused", 10,
                          ignore=HICCUPS)
        check("world stopped: the mission paused", bool(paused))
        status, _, _ = agvd.call("GET", "/healthz", key=key)
        check("agvd itself keeps running", status == 200 and agvd.proc.poll() is None)

        world = Proc("world", world_cmd)
        procs.append(world)
        world.wait_line(r"^ready$", 30)
        back = wait_for(lambda: all(v["state"] != "offline" and v["localization"]["localized"]
                                    for v in agvd.call("GET", "/api/v1/vehicles", key=key)[2]["items"]), 40, ignore=HICCUPS)
        check("world started again: the vehicles come back", bool(back), str(agvd.call("GET", "/api/v1/vehicles", key=key)[2]))
        done = wait_for(lambda: agvd.call("GET", f"/api/v1/missions/{m['id']}", key=key)[2]["state"] in ("completed", "failed"),
                        120, ignore=HICCUPS)
        _, _, final = agvd.call("GET", f"/api/v1/missions/{m['id']}", key=key)
        reasons = [e["reason"] for e in final.get("events", [])]
        check("the mission resumed and completed", done and final["state"] == "completed" and
              any("back; resuming" in r for r in reasons), json.dumps({"state": final["state"], "reasons": reasons}))
        _, _, v = agvd.call("GET", "/api/v1/vehicles/agv-2", key=key)
        check("the vehicle at the station", abs(v["pose"]["x"] - 16.5) < 0.2 and abs(v["pose"]["y"] - 4.8) < 0.2, str(v["pose"]))

        # The vda5050 profile against the same world: agvd leaves the devices to the vehicles.
        agvd.stop()
        agvd = None
        run_vda5050(services, site_file, tmp, procs)
    finally:
        for p in procs:  # the WMS first, then agvd, then the world
            if p.name == "wms":
                p.stop()
        if agvd:
            try:
                agvd.stop()
            except RuntimeError as e:
                print(str(e)[:300], flush=True)
        for p in reversed(procs):
            p.stop()
        if check.failures:
            for p in procs:
                print(f"--- {p.name} (last lines)\n" + "\n".join(p.lines[-15:]))
            if agvd:
                print(agvd.output(15))
        shutil.rmtree(tmp, ignore_errors=True)
    return check.summary()


if __name__ == "__main__":
    sys.exit(main())
