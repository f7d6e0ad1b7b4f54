"""dcone sweep under abuse: killed parents, bad executor specs, degenerate sweep
files, and a table that tells finished from failed points."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import psutil
import pytest
import xarray as xr
from typer.testing import CliRunner

import compare.scene.sweep
from compare.cli import app
from compare.config import ConfigError
from compare.output import is_finished
from compare.scene.sweep import gather, load_sweep, parse_executor, point_hash

# four cheap points: long enough that the sweep is still running after the first
FOUR = """
base = "small"
[set]
"rim.radius" = 8.0
[grid]
"sheet.size" = [12, 16]
"sheet.thickness" = [0.2, 0.1]
"""


def _processes_with_sid(sid: int) -> list[psutil.Process]:
    """Every live process whose ``os.getsid`` is ``sid`` (zombies are dead)."""
    alive = []
    for proc in psutil.process_iter():
        try:
            if os.getsid(proc.pid) == sid and proc.status() != psutil.STATUS_ZOMBIE:
                alive.append(proc)
        except (ProcessLookupError, PermissionError, psutil.Error):
            continue
    return alive


def _survivors(procs: list[psutil.Process], sid: int) -> list[psutil.Process]:
    left = {p.pid: p for p in _processes_with_sid(sid)}
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                left[p.pid] = p
        except psutil.Error:
            continue
    return list(left.values())


def _left_after(procs, sid, bound=5.0):
    """The processes still alive once ``bound`` seconds have passed (or none)."""
    # a correctness bound, not a speed target: an orphan would go on solving
    # the remaining points and then idle for ever; a helper such as the
    # multiprocessing resource tracker ends a moment after the parent
    deadline = time.monotonic() + bound
    while _survivors(procs, sid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return _survivors(procs, sid)


def _start_sweep(sweep_file, out, executor):
    argv = [sys.executable, "-m", "compare.cli", "sweep", str(sweep_file), "--out", str(out),
            "--executor", executor, "--no-progress"]
    # files, not pipes: an orphaned worker holding a pipe open would block the
    # reader; start_new_session: every process the sweep starts has its sid
    logs = sweep_file.parent
    with open(logs / "stdout", "w") as so, open(logs / "stderr", "w") as se:
        return subprocess.Popen(argv, stdout=so, stderr=se, start_new_session=True)


def _output(proc, sweep_file, timeout):
    proc.wait(timeout=timeout)
    logs = sweep_file.parent
    return (logs / "stdout").read_text(), (logs / "stderr").read_text()


def _wait_for_a_finished_point(proc, dirs):
    # one point done: the workers exist and are busy with the next ones
    while not any(is_finished(d) for d in dirs):
        assert proc.poll() is None, proc.returncode
        time.sleep(0.05)
    workers = psutil.Process(proc.pid).children(recursive=True)
    assert workers, "the sweep has no worker process"
    return workers


def _kill_all(procs):
    for p in procs:
        try:
            p.kill()
        except psutil.Error:
            pass


def _started_sweep(tmp_path, executor):
    """The four-point sweep started on ``executor``: its file, process and point dirs."""
    if executor.startswith("dask"):
        pytest.importorskip("distributed")
    p = tmp_path / "s.toml"
    p.write_text(FOUR)
    out = tmp_path / "out"
    dirs = [out / point_hash(scene) for _, scene in load_sweep(p)["points"]]
    return p, _start_sweep(p, out, executor), dirs


@pytest.mark.parametrize("executor", ["local:2", "dask-local:1"])
def test_no_process_of_the_sweep_survives_a_sigkilled_parent(tmp_path, executor):
    p, proc, dirs = _started_sweep(tmp_path, executor)
    workers = []
    try:
        workers = _wait_for_a_finished_point(proc, dirs)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        left = _left_after(workers, proc.pid)
        assert not left, f"alive 5 s after the parent's SIGKILL: {[q.pid for q in left]}"
    finally:
        if proc.poll() is None:
            proc.kill()
        _kill_all(_survivors(workers, proc.pid))


@pytest.mark.parametrize("executor", ["local:2", "dask-local:1"])
def test_sigterm_stops_the_sweep_like_ctrl_c(tmp_path, executor):
    p, proc, dirs = _started_sweep(tmp_path, executor)
    workers = []
    try:
        workers = _wait_for_a_finished_point(proc, dirs)
        proc.send_signal(signal.SIGTERM)  # the parent only, as `kill PID` does
        stdout, stderr = _output(proc, p, 120)
    finally:
        if proc.poll() is None:
            proc.kill()
    try:
        assert proc.returncode == 128 + signal.SIGTERM, stderr
        assert "Traceback" not in stderr and "Traceback" not in stdout
        assert stderr.strip() == ("terminated: finished points are kept; "
                                  "re-run to complete the rest")
        # the parent stopped its workers before it exited
        left = _left_after(workers, proc.pid)
        assert not left, f"alive after the SIGTERM: {[q.cmdline() for q in left]}"
    finally:
        _kill_all(_survivors(workers, proc.pid))
    finished = [d for d in dirs if is_finished(d)]
    assert 1 <= len(finished) < len(dirs)
    assert [q.name for q in dirs[0].parent.iterdir() if q.name.startswith(".")] == []  # none left
    assert all(not d.exists() for d in dirs if d not in finished)


WATCHED_CHILD = """
import os
import sys
import time

from compare.scene.sweep import _watch_parent

pid = os.fork()
if pid == 0:
    # off the captured pipes, which would keep the test waiting for this process
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    # no parent-death signal here: only the polling fallback can end this process
    _watch_parent(os.getppid(), interval=0.05)
    time.sleep(120)
    os._exit(3)
print(pid, flush=True)
"""


def test_parent_watchdog_ends_an_orphaned_worker():
    # the fallback where PR_SET_PDEATHSIG is not available: the middle process
    # exits at once, leaving its child to the watchdog
    res = subprocess.run([sys.executable, "-c", WATCHED_CHILD], capture_output=True,
                         text=True, check=True)
    child = psutil.Process(int(res.stdout))
    try:
        child.wait(timeout=5)  # a correctness bound: the sleep is 120 s
    except psutil.TimeoutExpired:
        child.kill()
        raise AssertionError("the orphaned child outlived its parent by 5 s") from None


# --- item 8: the executor spec ------------------------------------------------


@pytest.mark.parametrize(("spec", "parsed"), [
    ("local", ("local", 1)),
    ("local:1", ("local", 1)),
    ("local:12", ("local", 12)),
    ("dask-local", ("dask-local", 1)),
    ("dask-local:3", ("dask-local", 3)),
    ("dask:sched:8786", ("dask", "tcp://sched:8786")),
    ("dask:tcp://10.0.0.2:8786", ("dask", "tcp://10.0.0.2:8786")),
    ("dask:tls://sched.example.org:8786", ("dask", "tls://sched.example.org:8786")),
    ("dask:[::1]:8786", ("dask", "tcp://[::1]:8786")),
])
def test_executor_specs(spec, parsed):
    assert parse_executor(spec) == parsed


BAD_SPECS = [
    ("dask-local:0", "--executor 'dask-local:0': N = '0' must be a whole number of at least 1"),
    ("dask-local:x", "--executor 'dask-local:x': N = 'x' must be a whole number of at least 1"),
    ("local:0", "--executor 'local:0': N = '0' must be a whole number of at least 1"),
    ("local:-2", "--executor 'local:-2': N = '-2' must be a whole number of at least 1"),
    ("local:1.5", "--executor 'local:1.5': N = '1.5' must be a whole number of at least 1"),
    ("local:", "--executor 'local:': N = '' must be a whole number of at least 1"),
    ("dask", "--executor 'dask': dask needs the scheduler address, dask:HOST:PORT"),
    ("dask:", "--executor 'dask:': dask needs the scheduler address, dask:HOST:PORT"),
    ("dask:nohost", "--executor 'dask:nohost': expected dask:HOST:PORT or "
                    "dask:tcp://HOST:PORT, got address 'nohost'"),
    ("dask:nohost:port", "--executor 'dask:nohost:port': port 'port' must be a whole "
                         "number from 1 to 65535"),
    ("dask:nohost:0", "--executor 'dask:nohost:0': port '0' must be a whole "
                      "number from 1 to 65535"),
    ("dask:udp://h:1", "--executor 'dask:udp://h:1': expected dask:HOST:PORT or "
                       "dask:tcp://HOST:PORT, got address 'udp://h:1'"),
    ("threads:2", "--executor 'threads:2': expected local:N, dask-local:N or dask:HOST:PORT"),
]


@pytest.mark.parametrize(("spec", "message"), BAD_SPECS)
def test_bad_executor_specs(spec, message):
    with pytest.raises(ConfigError) as err:
        parse_executor(spec)
    assert str(err.value) == message


SMALL = """
base = "small"
[set]
"sheet.size" = 12
"rim.radius" = 8.0
[grid]
"sheet.thickness" = [0.2, 0.1]
"""


def _cli(args):
    return CliRunner().invoke(app, args)


@pytest.mark.parametrize(("spec", "message"), [BAD_SPECS[0], BAD_SPECS[1], BAD_SPECS[8]])
def test_bad_executor_is_exit_2_before_anything(tmp_path, spec, message):
    p = tmp_path / "s.toml"
    p.write_text(SMALL)
    out = tmp_path / "out"
    res = _cli(["sweep", str(p), "--out", str(out), "--executor", spec, "--no-progress"])
    assert res.exit_code == 2, res.output
    assert res.stderr == f"error: {message}\n"
    assert res.stdout == "" and not out.exists()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("where", ["nohost:1", "closed"])
def test_unreachable_scheduler_is_exit_2(tmp_path, where):
    pytest.importorskip("distributed")
    if where == "closed":
        where = f"127.0.0.1:{_closed_port()}"
    p = tmp_path / "s.toml"
    p.write_text(SMALL)
    out = tmp_path / "out"
    res = _cli(["sweep", str(p), "--out", str(out), "--executor", f"dask:{where}",
                "--no-progress"])
    assert res.exit_code == 2, res.output
    head = (f"error: --executor 'dask:{where}': cannot connect to the scheduler at "
            f"{where} (")
    assert res.stderr.startswith(head) and res.stderr.endswith(")\n"), res.stderr
    assert len(res.stderr.splitlines()) == 1 and "Traceback" not in res.stderr
    assert not out.exists()


# --- item 9: degenerate and oversized sweep files -----------------------------


@pytest.mark.parametrize(("text", "message"), [
    ("", "sweep file {p!r} is empty: it needs a [grid] table of the keys to sweep"),
    ("# only a comment\n", "sweep file {p!r} is empty: it needs a [grid] table of the keys "
                           "to sweep"),
    ('base = "small"\n', "sweep file {p!r} has no [grid] table: nothing to sweep "
                         "(dcone run solves one scene)"),
    ('base = "small"\n[set]\n"sheet.size" = 12\n',
     "sweep file {p!r} has no [grid] table: nothing to sweep (dcone run solves one scene)"),
    ('base = "small"\n[grid]\n', "sweep file {p!r}: [grid] is empty; give each swept key "
                                 "a list of values"),
])
def test_empty_sweeps_are_refused(tmp_path, text, message):
    p = tmp_path / "s.toml"
    p.write_text(text)
    msg = message.format(p=str(p))
    with pytest.raises(ConfigError) as err:
        load_sweep(p)
    assert str(err.value) == msg
    out = tmp_path / "out"
    res = _cli(["sweep", str(p), "--out", str(out), "--no-progress"])
    assert res.exit_code == 2 and res.stderr == f"error: {msg}\n"
    assert not out.exists()


HUGE = """
base = "small"
[grid]
"sheet.thickness" = [{t}]
"push.deflection" = [{d}]
"seed" = [{s}]
""".format(t=", ".join(str(0.01 + 0.001 * i) for i in range(100)),
           d=", ".join(str(0.05 + 0.001 * i) for i in range(100)),
           s=", ".join(str(i) for i in range(100)))


def test_oversized_grid_is_refused_before_expansion(tmp_path, monkeypatch):
    p = tmp_path / "s.toml"
    p.write_text(HUGE)
    calls = []
    real = compare.scene.sweep.load_scene
    monkeypatch.setattr(compare.scene.sweep, "load_scene",
                        lambda *a, **k: calls.append(a) or real(*a, **k))
    msg = ("[grid] has 1000000 points (sheet.thickness 100 x push.deflection 100 x "
           "seed 100), more than --max-points 10000")
    with pytest.raises(ConfigError) as err:
        load_sweep(p)
    assert str(err.value) == msg
    assert calls == []  # no point was built
    out = tmp_path / "out"
    res = _cli(["sweep", str(p), "--out", str(out), "--no-progress"])
    assert res.exit_code == 2 and res.stderr == f"error: {msg}\n"
    assert not out.exists()


def test_max_points_flag(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SMALL)
    with pytest.raises(ConfigError) as err:
        load_sweep(p, max_points=1)
    assert str(err.value) == ("[grid] has 2 points (sheet.thickness 2), more than "
                              "--max-points 1")
    assert len(load_sweep(p, max_points=2)["points"]) == 2
    out = tmp_path / "out"
    res = _cli(["sweep", str(p), "--out", str(out), "--max-points", "1", "--no-progress"])
    assert res.exit_code == 2
    assert res.stderr == ("error: [grid] has 2 points (sheet.thickness 2), more than "
                          "--max-points 1\n")
    res = _cli(["sweep", str(p), "--out", str(out), "--max-points", "0", "--no-progress"])
    assert res.exit_code == 2 and res.stderr == "error: --max-points 0 must be at least 1\n"
    assert not out.exists()


# --- item 13: hash and status in sweep.nc -------------------------------------


def test_sweep_nc_has_hash_and_status_like_the_csv(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SMALL.replace("[0.2, 0.1]", "[0.2, 0.1, 0.05]"))
    sw = load_sweep(p)
    out = tmp_path / "out"
    out.mkdir()
    hashes = [point_hash(scene) for _, scene in sw["points"]]
    # no solve: one point failed, one did not converge, one never ran
    (out / f"{hashes[0]}.failed.json").write_text(json.dumps({"error": "boom"}))
    (out / hashes[1]).mkdir()
    (out / hashes[1] / "NOT_CONVERGED").write_text("")
    rows = gather(sw, out)
    assert [r["status"] for r in rows] == ["failed", "not_converged", "missing"]
    header = (out / "sweep.csv").read_text().splitlines()[0]
    assert header == "sheet.thickness,hash,status"  # the csv is as it was
    with xr.open_dataset(out / "sweep.nc", engine="scipy") as ds:
        assert ds["status"].dims == ("sheet.thickness",)
        by_t = {float(t): (str(h), str(s)) for t, h, s in
                zip(ds["sheet.thickness"].values, ds["hash"].values, ds["status"].values,
                    strict=True)}
    assert by_t == {0.2: (hashes[0], "failed"), 0.1: (hashes[1], "not_converged"),
                    0.05: (hashes[2], "missing")}


# --- item 17: the help text ---------------------------------------------------


def test_sweep_argument_help_keeps_its_table_names():
    res = CliRunner().invoke(app, ["sweep", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    assert "sweep TOML file with base, set and grid tables" in res.output
    assert "base, ," not in res.output


def test_a_result_cascaded_onto_a_cancelled_future_is_not_reported():
    # dask's executor sets a finished task's result on its concurrent future from
    # an event-loop callback; while the sweep cancels them (Ctrl-C, SIGTERM) that
    # can meet a cancelled future, which the loop would log with a traceback
    import logging
    import sys
    from concurrent.futures import Future, InvalidStateError

    from compare.scene.sweep import _DropCancelledCascade

    f = Future()
    f.cancel()
    try:
        f.set_result(1)
    except InvalidStateError:
        race = logging.LogRecord("tornado.application", logging.ERROR, "", 0,
                                 "Exception in callback", None, sys.exc_info())
    other = logging.LogRecord("tornado.application", logging.ERROR, "", 0,
                              "Exception in callback", None, None)
    assert not _DropCancelledCascade().filter(race)
    assert _DropCancelledCascade().filter(other)
