"""Fault injection: what a hostile or careless user, a crash or a full disk does to the commands
and the campaign store.  Each case asserts the outcome: the message, the exit status, the store
compared with an uninterrupted run, and no softfmu entry left in a private TMPDIR.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from softfmu import tempdirs
from softfmu.campaign.engine import run_campaign
from softfmu.campaign.lock import CampaignLocked, FolderLock
from softfmu.campaign.spec import load
from softfmu.campaign.store import Store, StoreError
from softfmu.cosim.ssp import SSPError, open_ssp

from .test_campaign import _start, _wait_stored, assert_same_results, rows, short_spec

ROOT = Path(__file__).resolve().parent.parent


def softfmu(
    *args: str, env: dict[str, str] | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "softfmu.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=timeout,
    )


def private_tmp(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    t = tmp_path / "TMPDIR"
    t.mkdir()
    return t, dict(os.environ, TMPDIR=str(t))


def leftovers(tmp: Path) -> list[str]:
    return sorted(p.name for p in tmp.iterdir() if "softfmu" in p.name or p.name.startswith(("fmu-", "ssp-")))


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The short campaign (6 planar runs through the FMUs), uninterrupted."""
    tmp = tmp_path_factory.mktemp("reference")
    out = run_campaign(load(short_spec(tmp)), tmp / "run", progress=None)
    assert out.counts == {"ok": 6} and out.passed
    return tmp / "run"


# -- 1. one writer per campaign folder ----------------------------------------------------------
def test_a_second_writer_is_refused_and_a_stale_lock_is_taken_over(tmp_path: Path, reference: Path) -> None:
    spec, folder = short_spec(tmp_path), tmp_path / "run"
    first = _start(spec, folder)
    _wait_stored(folder, 1, first)
    second = softfmu("campaign", str(spec), "--out", str(folder), "--quiet", "--restart")
    assert second.returncode == 1, second.stderr
    assert f"is in use by another campaign process (PID {first.pid} " in second.stderr
    assert "started 20" in second.stderr and "Traceback" not in second.stderr
    os.killpg(first.pid, signal.SIGKILL)  # the holder dies without releasing: a stale lock
    first.wait()
    again = softfmu("campaign", str(spec), "--out", str(folder), "--quiet")
    assert again.returncode == 0, again.stderr
    assert f"took over the lock left by PID {first.pid}" in again.stderr
    assert_same_results(folder, reference)  # the refused --restart discarded nothing


def test_the_lock_is_shared_within_a_process_and_released_after(tmp_path: Path) -> None:
    with FolderLock(tmp_path), FolderLock(tmp_path):  # the engine, then the report it writes
        holder = json.loads((tmp_path / ".lock").read_text())
        assert holder["pid"] == os.getpid()
        code = f"from softfmu.campaign.lock import FolderLock\nwith FolderLock({str(tmp_path)!r}): pass"
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert r.returncode == 1 and f"PID {os.getpid()}" in r.stderr
    with FolderLock(tmp_path):  # released: free again, with no stale holder to report
        pass
    assert (tmp_path / ".lock").read_text() == ""
    (tmp_path / "file").write_text("")
    with (
        pytest.raises(CampaignLocked, match="Cannot open its lock file"),
        FolderLock(tmp_path / "file" / "x"),
    ):
        pass


# -- 2. verified series -------------------------------------------------------------------------
def test_damaged_and_missing_series_are_run_again(
    tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "run"
    shutil.copytree(reference, folder)
    (folder / ".lock").unlink(missing_ok=True)
    s3 = folder / "series" / "run_000003.npz"
    s3.write_bytes(s3.read_bytes()[:100])  # truncated
    (folder / "series" / "run_000001.npz").unlink()  # deleted
    out = run_campaign(load(short_spec(tmp_path)), folder, progress=None)
    err = capsys.readouterr().err
    assert "run 3: its series file series/run_000003.npz is damaged" in err
    assert "run 1: its series file series/run_000001.npz is missing" in err
    assert out.ran == 2 and out.counts == {"ok": 6}
    assert_same_results(folder, reference)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["rerun_damaged"] == 2
    assert (
        "2 run(s) were run again because their stored series was damaged"
        in (folder / "report.md").read_text()
    )


def test_report_only_names_a_damaged_series_instead_of_a_zip_traceback(
    tmp_path: Path, reference: Path
) -> None:
    folder = tmp_path / "run"
    shutil.copytree(reference, folder)
    s3 = folder / "series" / "run_000003.npz"
    s3.write_bytes(b"\0" * 64)
    r = softfmu("campaign", str(short_spec(tmp_path)), "--out", str(folder), "--report-only")
    assert r.returncode == 0, r.stderr
    assert "run 3: its series file series/run_000003.npz is damaged" in r.stderr
    assert "without --report-only to run them again" in r.stderr
    assert "BadZipFile" not in r.stderr and "Traceback" not in r.stderr
    assert "5/6 runs stored" in r.stdout
    r = softfmu("campaign", str(short_spec(tmp_path)), "--out", str(folder), "--retry-failed", "--quiet")
    assert r.returncode == 0, r.stderr
    assert_same_results(folder, reference)


# -- 3. nothing left in TMPDIR ------------------------------------------------------------------
def test_campaigns_and_runs_leave_no_temporary_files(ssps: Path, tmp_path: Path) -> None:
    tmp, env = private_tmp(tmp_path)
    spec = short_spec(tmp_path)
    r = softfmu("campaign", str(spec), "--out", str(tmp_path / "c"), "--runs", "2", "--quiet", env=env)
    assert r.returncode == 0, r.stderr
    assert leftovers(tmp) == []  # was: every run's unpacked FMUs (7.6 MB per 3D run)

    # SIGTERM or Ctrl-C in the middle of `softfmu run`: exit 143 / 130, the rows so far written,
    # the summary says where it stopped, its unpacked FMUs removed
    for sig, rc in ((signal.SIGTERM, 143), (signal.SIGINT, 130)):
        out_dir = tmp_path / f"o{rc}"
        cmd = [sys.executable, "-m", "softfmu.cli", "run", str(ssps / "planar.ssp"), "--stop-time", "200"]
        proc = subprocess.Popen(
            [*cmd, "--out", str(out_dir), "--no-plots"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        t0 = time.monotonic()
        while not list(tmp.glob("softfmu-*/fmu-*")) and time.monotonic() - t0 < 120:
            time.sleep(0.05)
        time.sleep(3.0)  # loading and initialization done, most likely stepping
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == rc, err
        assert "Traceback" not in err and "fatal" not in err
        summary = json.loads((out_dir / "planar_summary.json").read_text())
        assert summary["status"] == "interrupted" and "at step" in summary["message"]
        done = summary["steps_done"]
        assert 0 <= done < summary["n_steps"]
        csv_rows = (out_dir / "planar.csv").read_text().count("\n") - 1
        assert csv_rows == done + 1  # t0 and every step done
        assert f"{done} of {summary['n_steps']} steps" in out
        assert leftovers(tmp) == []

    # kill -9 of the whole campaign: what it left is swept by the next softfmu command
    folder = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "softfmu.cli", "campaign", str(spec), "--out", str(folder), "--quiet"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    _wait_stored(folder, 2, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(0.2)
    assert leftovers(tmp), "the killed campaign left nothing to sweep (the test proves nothing)"
    r = softfmu("campaign", str(spec), "--out", str(folder), "--quiet", env=env)
    assert r.returncode == 0, r.stderr
    assert leftovers(tmp) == []


def test_sweep_spares_live_processes_and_other_files(tmp_path: Path) -> None:
    live = tmp_path / f"softfmu-{os.getpid()}-{tempdirs._start_ticks(os.getpid())}"
    reused = tmp_path / f"softfmu-{os.getpid()}-1"  # this PID, but another process's start time
    dead = tmp_path / "softfmu-999999999-5"
    other = tmp_path / "softfmu-notes"
    for p in (live, reused, dead, other):
        p.mkdir()
    removed = tempdirs.sweep(tmp_path)
    assert sorted(removed) == sorted([reused, dead])
    assert live.exists() and other.exists()


# -- 5. SSPs are closed -------------------------------------------------------------------------
def _ssp_copy(ssps: Path, tmp_path: Path, name: str = "pendulum_pcc") -> Path:
    dst = tmp_path / name
    shutil.copytree(ssps / name, dst)
    return dst


def test_an_ssp_may_not_point_outside_itself(ssps: Path, tmp_path: Path) -> None:
    folder = _ssp_copy(ssps, tmp_path)
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text(encoding="utf-8")
    comp = next(p for p in (folder / "resources").glob("Plant_*.fmu"))
    outside = tmp_path / comp.name
    shutil.copy(comp, outside)
    ssd.write_text(text.replace(f'source="resources/{comp.name}"', f'source="{outside}"'), encoding="utf-8")
    with pytest.raises(SSPError, match="points outside the SSP"), open_ssp(folder):
        pass
    with open_ssp(folder, allow_external=True) as system:  # the explicit option
        assert system.components["plant"].path == outside
    r = softfmu("validate", str(folder))
    assert r.returncode == 1 and "points outside the SSP" in r.stdout and "--allow-external" in r.stdout
    ssd.write_text(text.replace('source="resources/', 'source="../../etc/passwd#', 1), encoding="utf-8")
    with pytest.raises(SSPError, match="points outside the SSP"), open_ssp(folder):
        pass
    ssv = next(folder.glob("resources/*.ssv"))
    ssd.write_text(text.replace(f'source="resources/{ssv.name}"', 'source="/etc/passwd"'), encoding="utf-8")
    with (
        pytest.raises(SSPError, match="parameter binding source '/etc/passwd' points outside"),
        open_ssp(folder),
    ):
        pass


def test_archive_size_limits_and_damaged_deflate_data(
    ssps: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = _ssp_copy(ssps, tmp_path)
    archive = tmp_path / "s.ssp"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(folder).as_posix())
    with open_ssp(archive):
        pass
    monkeypatch.setenv("SOFTFMU_SSP_MAX_BYTES", "1000")
    with (
        pytest.raises(SSPError, match=r"unpacks to \d+ bytes, more than the limit of 1000"),
        open_ssp(archive),
    ):
        pass
    monkeypatch.delenv("SOFTFMU_SSP_MAX_BYTES")
    monkeypatch.setenv("SOFTFMU_SSP_MAX_BYTES", "lots")
    with pytest.raises(SSPError, match="SOFTFMU_SSP_MAX_BYTES must be a whole number"), open_ssp(archive):
        pass
    monkeypatch.delenv("SOFTFMU_SSP_MAX_BYTES")
    data = bytearray(archive.read_bytes())
    with zipfile.ZipFile(archive) as z:
        info = z.getinfo("SystemStructure.ssd")
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for k in range(start + 10, start + 60):  # scramble the compressed bytes, keep the headers
        data[k] ^= 0x5A
    broken = tmp_path / "broken.ssp"
    broken.write_bytes(bytes(data))
    with pytest.raises(SSPError, match="Damaged SSP archive"), open_ssp(broken):
        pass


def test_validate_reports_every_file(ssps: Path, tmp_path: Path) -> None:
    folder = _ssp_copy(ssps, tmp_path)
    r = softfmu("validate", str(folder), str(tmp_path / "missing.ssp"), str(folder))
    assert r.returncode == 1
    assert r.stdout.count(f"{folder}: ok") == 2 and "missing.ssp: 1 problem" in r.stdout
    assert "1 of 3 invalid" in r.stderr


# -- 7. clear errors for a damaged or unwritable store --------------------------------------------
def test_a_corrupt_index_is_refused_and_restart_starts_over(tmp_path: Path) -> None:
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / "runs.sqlite").write_bytes(b"this is not a database" * 100)
    spec = short_spec(tmp_path)
    r = softfmu("campaign", str(spec), "--out", str(folder), "--runs", "1", "--quiet")
    assert r.returncode == 1 and "is damaged or not a campaign index" in r.stderr, r.stderr
    assert "use --restart to start over" in r.stderr and "Traceback" not in r.stderr
    r = softfmu("campaign", str(spec), "--out", str(folder), "--runs", "1", "--quiet", "--restart")
    assert r.returncode == 0, r.stderr
    assert sorted(rows(folder)) == [-1, 0]


def test_an_unwritable_folder_and_a_full_disk_give_one_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_connect = sqlite3.connect

    def readonly(*a: object, **k: object) -> sqlite3.Connection:
        raise sqlite3.OperationalError("attempt to write a readonly database")

    monkeypatch.setattr(sqlite3, "connect", readonly)
    with pytest.raises(StoreError, match="Cannot open the campaign index for writing"):
        Store(tmp_path / "ro")
    monkeypatch.setattr(sqlite3, "connect", real_connect)

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with Store(tmp_path / "full") as st:
        monkeypatch.setattr(os, "fsync", full)
        with pytest.raises(StoreError, match="No space left on device"):
            st.put({"index": 0, "status": "ok", "series": b"x" * 100, "metrics": {}})
        monkeypatch.undo()
        assert list((tmp_path / "full" / "series").iterdir()) == []  # no .tmp left behind
        assert st.done() == {}


def test_bad_worker_count_is_refused_by_name(tmp_path: Path) -> None:
    r = softfmu(
        "campaign", str(short_spec(tmp_path)), "--out", str(tmp_path / "w"), "--workers", "-1", "--quiet"
    )
    assert r.returncode == 1 and "--workers must be a whole number >= 1, got -1" in r.stderr
    assert "Traceback" not in r.stderr


# -- 9. summary.json is JSON ------------------------------------------------------------------------
def test_summary_json_has_no_bare_nan(reference: Path) -> None:
    def refuse(name: str) -> None:
        raise AssertionError(f"summary.json contains {name}")

    json.loads((reference / "summary.json").read_text(), parse_constant=refuse)


# -- Dask as a user deploys it ----------------------------------------------------------------------
def test_a_dask_worker_killed_mid_campaign_loses_nothing(tmp_path: Path, reference: Path) -> None:
    """A `dask scheduler` and two `dask worker` processes started from the command line; one
    worker is killed (SIGKILL) while it holds runs: they are resubmitted, every run is stored
    exactly once, and the results equal the local pool's."""
    import psutil

    dask = Path(sys.executable).with_name("dask")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    sched_file = tmp_path / "scheduler.json"
    procs = [
        subprocess.Popen(
            [str(dask), "scheduler", "--scheduler-file", str(sched_file), "--port", "0", "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
        )
    ]
    try:
        t0 = time.monotonic()
        while not sched_file.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        for k in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        str(dask),
                        "worker",
                        address,
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--name",
                        f"w{k}",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    env=env,
                    start_new_session=True,
                )
            )
        spec, folder = short_spec(tmp_path), tmp_path / "dask"
        camp = _start(spec, folder, "--scheduler", address)
        # kill a worker while one of its runs is in flight (its run process is a child of it)
        victim = None
        t0 = time.monotonic()
        while victim is None and time.monotonic() - t0 < 120:
            for p in procs[1:]:
                kids = psutil.Process(p.pid).children(recursive=True)
                if any("softfmu.campaign.child" in " ".join(c.cmdline()) for c in kids):
                    victim = p
                    break
            assert camp.poll() is None, camp.communicate()
            time.sleep(0.05)
        assert victim is not None, "no run seen in flight on a worker"
        os.killpg(victim.pid, signal.SIGKILL)
        out, err = camp.communicate(timeout=600)
        assert camp.returncode == 0, err
        assert sorted(rows(folder)) == list(range(-1, 6))
        assert_same_results(folder, reference)
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def test_parameter_messages_for_infinite_and_boolean_values() -> None:
    from softfmu.errors import ParameterError
    from softfmu.params import Robot3DParams

    with pytest.raises(ParameterError, match=r"Segment 2: m must be a finite number > 0 kg, got inf\.$"):
        Robot3DParams.uniform(2).replace(m=[1.0, math.inf])
    with pytest.raises(ParameterError, match="m must be a number \\(a Real\\), got the Boolean True"):
        Robot3DParams.uniform(2).replace(m=True)
    with pytest.raises(ParameterError, match=r"Segment 1: m must be > 0 kg, got -1\.$"):
        Robot3DParams.uniform(2).replace(m=[-1.0, 1.0])
