"""Fault injection: what a hostile or careless user, a crash or a full disk does to the commands
and the campaign store.  Each case asserts the outcome: the message, the exit status, the store
compared with an uninterrupted run, and no softfmu entry left in a private TMPDIR.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
import tracemalloc
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softfmu import tempdirs
from softfmu.campaign.engine import run_campaign
from softfmu.campaign.lock import CampaignLocked, FolderLock
from softfmu.campaign.spec import load
from softfmu.campaign.store import Store, StoreError
from softfmu.cosim.ssp import SSPError, open_ssp

from .conftest import assert_same_results, rows, short_spec, start_campaign, wait_stored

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


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``softfmu ARGS`` in this process (faster than a subprocess): status, stdout, stderr."""
    from softfmu.cli import main

    capsys.readouterr()
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def private_tmp(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    t = tmp_path / "TMPDIR"
    t.mkdir()
    return t, dict(os.environ, TMPDIR=str(t))


def leftovers(tmp: Path) -> list[str]:
    return sorted(p.name for p in tmp.iterdir() if "softfmu" in p.name or p.name.startswith(("fmu-", "ssp-")))


# -- 1. one writer per campaign folder ----------------------------------------------------------
@pytest.mark.integration  # ~25 s of CPU: a campaign killed and run again (the default run: the lock itself)
def test_a_second_writer_is_refused_and_a_stale_lock_is_taken_over(tmp_path: Path, reference: Path) -> None:
    spec, folder = short_spec(tmp_path), tmp_path / "run"
    first = start_campaign(spec, folder)
    wait_stored(folder, 1, first)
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
    out = run_campaign(load(short_spec(tmp_path)), folder, workers=1, progress=None)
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
    again = ("--retry-failed", "--quiet", "--no-report")
    r = softfmu("campaign", str(short_spec(tmp_path)), "--out", str(folder), *again)
    assert r.returncode == 0, r.stderr
    assert_same_results(folder, reference)


# -- 3. nothing left in TMPDIR ------------------------------------------------------------------
def _stepping(csv: Path) -> bool:
    """Whether ``softfmu run`` has written rows to its CSV (its first blocks of steps)."""
    return csv.exists() and csv.stat().st_size > 0


def test_campaigns_and_runs_leave_no_temporary_files(ssps: Path, tmp_path: Path) -> None:
    tmp, env = private_tmp(tmp_path)
    spec = short_spec(tmp_path)
    r = softfmu("campaign", str(spec), "--out", str(tmp_path / "c"), "--runs", "1", "--quiet", env=env)
    assert r.returncode == 0, r.stderr
    assert leftovers(tmp) == []  # was: every run's unpacked FMUs (7.6 MB per 3D run); 2 runs here

    # SIGTERM or Ctrl-C in the middle of `softfmu run`: exit 143 / 130, the rows so far written,
    # the summary says where it stopped, its unpacked FMUs removed
    for sig, rc in ((signal.SIGTERM, 143), (signal.SIGINT, 130)):
        out_dir = tmp_path / f"o{rc}"
        # 1000 s of the planar system take ~12 s on a quiet machine: the signal lands while stepping
        cmd = [sys.executable, "-m", "softfmu.cli", "run", str(ssps / "planar.ssp"), "--stop-time", "1000"]
        proc = subprocess.Popen(
            [*cmd, "--out", str(out_dir), "--no-plots"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        csv = out_dir / "planar.csv"
        t0 = time.monotonic()  # the CSV gets its first rows once the FMUs are stepping
        while not _stepping(csv) and proc.poll() is None and time.monotonic() - t0 < 120:
            time.sleep(0.05)
        time.sleep(0.5)
        assert proc.poll() is None, "the run ended before the signal (the test proves nothing)"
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


@pytest.mark.integration  # a whole campaign and its resume (~20 s of CPU); the default tier: the above
def test_a_killed_campaign_leaves_what_the_next_command_sweeps(tmp_path: Path) -> None:
    """kill -9 of the whole campaign: what it left in TMPDIR is swept by the next softfmu command."""
    tmp, env = private_tmp(tmp_path)
    spec = short_spec(tmp_path)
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
    wait_stored(folder, 2, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(0.2)
    assert leftovers(tmp), "the killed campaign left nothing to sweep (the test proves nothing)"
    r = softfmu("campaign", str(spec), "--out", str(folder), "--quiet", env=env)
    assert r.returncode == 0, r.stderr
    assert leftovers(tmp) == []


def test_an_error_exit_leaves_no_temporary_files(ssps: Path, tmp_path: Path) -> None:
    tmp, env = private_tmp(tmp_path)
    # the FMUs are unpacked and instantiated, then the plant refuses its mass: exit 1
    r = softfmu(
        "run", str(ssps / "planar.ssp"), "--set", "plant.m[1]=-1", "--out", str(tmp_path / "o"), "-q", env=env
    )
    assert r.returncode == 1 and "m must be > 0 kg, got -1" in r.stderr, r.stderr
    assert r.stderr.count("softfmu: error:") == 1 and "Traceback" not in r.stderr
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


def _zip_ssp(folder: Path, archive: Path, extra: dict[str, bytes] | None = None) -> Path:
    """``folder`` packed as the SSP archive ``archive`` (deflated), plus the members ``extra``."""
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(folder).as_posix())
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return archive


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
    archive = _zip_ssp(folder, tmp_path / "s.ssp")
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
    from softfmu.cosim import run_ssp

    with pytest.raises(SSPError, match="Damaged SSP archive"):  # the Python API: SSPError, not zlib.error
        run_ssp(broken, log=None)
    ssd = folder / "SystemStructure.ssd"  # a schema violation: SSPError, not lxml's exception
    ssd.write_text(ssd.read_text(encoding="utf-8").replace("<ssd:System ", "<ssd:System bogus='1' ", 1))
    with pytest.raises(SSPError, match="bogus"):
        run_ssp(folder, log=None)


def test_a_member_whose_header_understates_its_size_is_refused(
    ssps: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A member that declares 100 bytes but inflates to 5 MB passes the declared-size check and
    is cut off while it unpacks: refused as damaged (zipfile reads no more than the declared
    size, and the CRC of what it read does not match)."""
    folder = _ssp_copy(ssps, tmp_path)
    archive = _zip_ssp(folder, tmp_path / "liar.ssp", {"resources/big.bin": bytes(5 << 20)})
    data = bytearray(archive.read_bytes())
    with zipfile.ZipFile(archive) as z:
        info = z.getinfo("resources/big.bin")
    real = info.file_size.to_bytes(4, "little")
    lie = (100).to_bytes(4, "little")
    data[info.header_offset + 22 : info.header_offset + 26] = lie  # the local header
    name = info.filename.encode()
    heads = [k for k in range(len(data) - 46) if data[k : k + 4] == b"PK\x01\x02"]  # central entries
    (central,) = [k for k in heads if data[k + 46 : k + 46 + len(name)] == name]
    assert data[central + 24 : central + 28] == real
    data[central + 24 : central + 28] = lie  # and the central directory
    archive.write_bytes(bytes(data))
    with zipfile.ZipFile(archive) as z:
        assert z.getinfo("resources/big.bin").file_size == 100  # the lie is what a reader sees
    monkeypatch.setenv("SOFTFMU_SSP_MAX_BYTES", str(1 << 20))
    with pytest.raises(SSPError, match="Damaged SSP archive") as exc, open_ssp(archive):
        pass
    assert "CRC" in str(exc.value) and "big.bin" in str(exc.value)  # cut off at the declared 100 bytes


def test_validate_reports_every_file(ssps: Path, tmp_path: Path) -> None:
    folder = _ssp_copy(ssps, tmp_path)
    r = softfmu("validate", str(folder), str(tmp_path / "missing.ssp"), str(folder))
    assert r.returncode == 1
    assert r.stdout.count(f"{folder}: ok") == 2 and "missing.ssp: 1 problem" in r.stdout
    assert "1 of 3 invalid" in r.stderr


# -- 6. bounded resources: rows stream to disk, steps and times are checked ----------------------
def _peak_bytes(fn: Any) -> tuple[Any, int]:
    """fn()'s result and the peak of the memory Python and numpy allocated while it ran."""
    tracemalloc.start()
    try:
        out = fn()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_master_rows_stream_to_disk_and_the_csv_is_written_as_the_run_goes(
    ssps: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from softfmu import recording
    from softfmu.campaign.store import pack_series
    from softfmu.cosim import CosimResult, run_ssp

    monkeypatch.setattr(recording, "CHUNK_BYTES", 16 * 8 * 64)  # 64 rows of 16 values per chunk
    csv = tmp_path / "run.csv"
    seen: list[int] = []

    def progress(frac: float) -> None:  # the CSV on disk in the middle of the run
        if 0.45 < frac < 0.55 and not seen:
            seen.append(csv.stat().st_size)

    def run(steps: int) -> Any:
        return run_ssp(
            ssps / "pendulum_pcc.ssp", stop_time=steps * 0.02, csv=csv, progress=progress, log=None
        )

    run(200)
    short, peak_short = _peak_bytes(lambda: run(200))
    seen.clear()
    res, peak_long = _peak_bytes(lambda: run(2000))
    # the rows of 2000 steps (16 values each) are 250 kB: they are not in memory
    assert peak_long - peak_short < 64_000, (peak_short, peak_long)
    lines = csv.read_text(encoding="utf-8").splitlines(keepends=True)
    assert len(lines) == 2002
    # in the middle of the run, its first chunks of 64 rows were on disk, not the rest
    assert seen and len("".join(lines[:65])) <= seen[0] < len("".join(lines[:1940])), seen
    assert len(res.t) == 2001 and res.status == "ok" and not res.data.flags.writeable
    copy = tmp_path / "copy.csv"
    res.to_csv(copy)
    assert copy.read_bytes() == csv.read_bytes()  # bit for bit what to_csv writes
    back = CosimResult.from_csv(csv)
    np.testing.assert_array_equal(back.data, res.data)
    np.testing.assert_array_equal(back.t, 0.02 * np.arange(2001))
    in_memory = CosimResult(np.array(res.t), res.names, np.array(res.data))
    with (
        np.load(io.BytesIO(pack_series(res, 100))) as a,
        np.load(io.BytesIO(pack_series(in_memory, 100))) as b,
    ):
        assert a.files == b.files
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k])
    thin = res.thinned(300)
    assert len(thin.t) <= 301 and thin.t[-1] == res.t[-1]
    np.testing.assert_array_equal(thin.data, res.data[recording.thin_index(2001, 300)])


@pytest.mark.parametrize("loop", ["sampled", "continuous"])
def test_library_loops_stream_their_rows_to_disk(
    loop: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from softfmu import recording
    from softfmu.scenarios import load as load_scenario
    from softfmu.sim.closed_loop import ClosedLoopResult, simulate
    from softfmu.sim.continuous import simulate_continuous
    from softfmu.sim.metrics import metrics

    monkeypatch.setattr(recording, "CHUNK_BYTES", 8 * 8 * 64)
    sc = load_scenario("pendulum")

    def run(t_end: float, csv: Path | None = None) -> Any:
        fn = simulate if loop == "sampled" else simulate_continuous
        return fn(sc.plant(), sc.controller(), sc.reference(), sc.h, t_end, csv=csv)  # type: ignore[operator]

    run(20 * sc.h)
    _, peak_short = _peak_bytes(lambda: run(100 * sc.h, tmp_path / "r.csv"))
    res, peak_long = _peak_bytes(lambda: run(1000 * sc.h, tmp_path / "r.csv"))
    width = sum(v.shape[1] for v in res.signals.values()) + 1
    assert res.rows is not None and res.rows.n_rows == len(res.t) == 1001
    assert not res.t.flags.writeable and not res["plant.q_true"].flags.writeable  # memory maps
    if loop == "sampled":  # (the stiff loop's kernels churn small arrays: tracemalloc is noisy there)
        assert peak_long - peak_short < 900 * width * 8 / 4, (peak_short, peak_long, width)
    in_memory = ClosedLoopResult(np.array(res.t), {k: np.array(v) for k, v in res.signals.items()})
    in_memory.to_csv(tmp_path / "m.csv")
    assert (tmp_path / "m.csv").read_bytes() == (tmp_path / "r.csv").read_bytes()
    w = sc.windows()
    np.testing.assert_equal(metrics(res, **w).as_dict(), metrics(in_memory, **w).as_dict())


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (("--stop-time", "2e4", "--step-size", "1e-3"), "is 2e+07 communication steps, more than the limit"),
        (("--stop-time", "1e6"), "is 5e+07 communication steps, more than the limit of 10000000"),
        (("--stop-time", "1e300"), "more than the limit of 10000000 (allow it with max_steps, --max-steps"),
        (("--stop-time", "inf"), "stop time must be a finite number of seconds, got inf"),
        (("--stop-time", "nan"), "stop time must be a finite number of seconds, got nan"),
        (("--start-time=-inf",), "start time must be a finite number of seconds, got -inf"),
        (("--stop-time", "2", "--max-steps", "50"), "is 100 communication steps, more than the limit of 50"),
    ],
)
def test_stop_times_and_step_counts_are_checked_before_anything_is_allocated(
    ssps: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], args: tuple[str, ...], text: str
) -> None:
    rc, out, err = cli(capsys, "run", str(ssps / "pendulum_pcc.ssp"), *args, "--out", str(tmp_path), "-q")
    assert rc == 1 and text in err, err
    assert err.count("\n") == 1 and "internal error" not in err and "MemoryError" not in err


def test_max_steps_lets_a_longer_run_through(
    ssps: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, out, err = cli(
        capsys, "run", str(ssps / "pendulum_pcc.ssp"), "--stop-time", "2", "--max-steps", "100",
        "--out", str(tmp_path), "--no-plots", "-q",
    )  # fmt: skip
    assert rc == 0, err
    assert "100 of 100 steps" in out


# -- 4. and 9. integers in range, no Booleans for Reals -----------------------------------------------
@pytest.mark.parametrize(
    ("assignment", "text"),
    [
        ("plant.noise_seed=4294967296", "4294967296 is outside the range of an FMI Integer"),
        ("reference.kind[1]=4294967296", "4294967296 is outside the range of an FMI Integer"),
        ("plant.noise_seed=2147483648", "2147483648 is outside the range of an FMI Integer [-2147483648,"),
        ("plant.noise_seed=-2147483649", "-2147483649 is outside the range of an FMI Integer"),
        ("plant.noise_seed=1.5", "1.5 is not a valid Integer (an integral number)"),
        ("plant.m[1]=true", "is not a valid Real (a number)"),
    ],
)
def test_out_of_range_integers_and_booleans_for_reals_are_refused(
    ssps: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], assignment: str, text: str
) -> None:
    rc, out, err = cli(
        capsys, "run", str(ssps / "pendulum_pcc.ssp"), "--set", assignment, "--out", str(tmp_path), "-q"
    )
    name = assignment.partition("=")[0]
    assert rc == 1 and f"override {name!r}: " in err and text in err, err
    assert "got -2147483648" not in err and err.count("\n") == 1


# -- 7. clear errors for a damaged or unwritable store --------------------------------------------
def test_a_corrupt_index_is_refused_and_restart_starts_over(tmp_path: Path) -> None:
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / "runs.sqlite").write_bytes(b"this is not a database" * 100)
    spec = short_spec(tmp_path, "monolithic")  # the store's check: library runs suffice
    r = softfmu("campaign", str(spec), "--out", str(folder), "--runs", "1", "--quiet")
    assert r.returncode == 1 and "is damaged or not a campaign index" in r.stderr, r.stderr
    assert "use --restart to start over" in r.stderr and "Traceback" not in r.stderr
    r = softfmu("campaign", str(spec), "--out", str(folder), "--runs", "1", "-q", "--restart", "--no-report")
    assert r.returncode == 0, r.stderr
    assert sorted(rows(folder)) == [-1, 0]
    assert "verdict: PASS" in r.stdout and not (folder / "report.html").exists()  # judged, not reported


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
    r = softfmu("campaign", str(short_spec(tmp_path)), "--report-only", "--no-report")
    assert r.returncode == 1 and r.stderr == (
        "softfmu: error: --no-report and --report-only exclude each other: give one.\n"
    )


# -- 9. summary.json is JSON ------------------------------------------------------------------------
def test_summary_json_has_no_bare_nan(reference: Path) -> None:
    def refuse(name: str) -> None:
        raise AssertionError(f"summary.json contains {name}")

    json.loads((reference / "summary.json").read_text(), parse_constant=refuse)


# -- 9. the smaller ones --------------------------------------------------------------------------
def _with_plant_mass(ssps: Path, tmp_path: Path, value: str, name: str) -> Path:
    folder = tmp_path / name
    shutil.copytree(ssps / "pendulum_pcc", folder)
    ssv = folder / "resources" / "plant_nominal.ssv"
    text = ssv.read_text(encoding="utf-8")
    start = text.index('<ssv:Parameter name="m[1]">')
    at = text.index('value="', start) + len('value="')
    ssv.write_text(text[:at] + value + text[text.index('"', at) :], encoding="utf-8")
    return folder


def test_validate_initializes_the_parameter_sets(
    ssps: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    nan = _with_plant_mass(ssps, tmp_path, "NaN", "nan_mass")
    negative = _with_plant_mass(ssps, tmp_path, "-1.0", "negative_mass")
    rc, out, err = cli(capsys, "validate", str(nan), str(negative), str(ssps / "pendulum_pcc"))
    assert rc == 1 and "2 of 3 invalid" in err
    assert f"{nan}: 1 problem:\n  parameter set 'nominal': component 'plant' does not initialize: " in out
    assert "Segment 1: m must be a finite number > 0 kg, got nan." in out
    assert "Segment 1: m must be > 0 kg, got -1." in out
    assert f"{ssps / 'pendulum_pcc'}: ok" in out


def test_a_bad_mass_reads_the_same_in_the_library_and_both_fmu_kinds(ssp_folders: list[Path]) -> None:
    from softfmu.cosim import run_ssp
    from softfmu.errors import FMUError, ParameterError
    from softfmu.params import Robot3DParams

    if len(ssp_folders) < 2:
        pytest.skip("no native FMUs on this platform")
    for value, text in (
        (math.nan, "Segment 1: m must be a finite number > 0 kg, got nan."),
        (-math.inf, "Segment 1: m must be a finite number > 0 kg, got -inf."),
        (-1.0, "Segment 1: m must be > 0 kg, got -1."),
    ):
        with pytest.raises(ParameterError) as lib:
            Robot3DParams.uniform(1).replace(m=[value])
        assert str(lib.value) == text
        for folder in ssp_folders:  # the pythonfmu plant, then its native twin
            with pytest.raises(FMUError) as fmu:
                run_ssp(
                    next(folder.rglob("pendulum_pcc.ssp")),
                    stop_time=0.04,
                    overrides={"plant.m[1]": value},
                    log=None,
                )
            assert str(fmu.value).endswith(f": {text}"), (folder, str(fmu.value))


def test_runs_in_threads_get_their_own_fmu_messages(ssp_folders: list[Path]) -> None:
    """fmpy's logger proxy keeps one target per process: six runs at once in threads, every
    other one with a bad mass of its own, each reports its own FMU's message (the master routes
    them by componentEnvironment; with a callback per run they went to the last run registered,
    and a freed one crashed the process)."""
    import threading

    from softfmu.cosim import run_ssp
    from softfmu.errors import FMUError

    if len(ssp_folders) < 2:
        pytest.skip("no native FMUs on this platform")
    ssp = next(ssp_folders[1].rglob("planar.ssp"))
    out: dict[int, str] = {}

    def run(i: int) -> None:
        bad = {"plant.m[1]": -1.0 - i} if i % 2 else {}
        try:
            out[i] = run_ssp(ssp, stop_time=0.2, overrides=bad, log=None).status
        except FMUError as exc:
            out[i] = str(exc)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(6):
        own = "ok" if i % 2 == 0 else f"m must be > 0 kg, got {-1 - i}."
        assert out[i].endswith(own), (i, out[i])


def test_a_run_that_diverges_at_t0_says_so(
    ssps: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, out, err = cli(
        capsys, "run", str(ssps / "pendulum_pcc.ssp"), "--stop-time", "1",
        "--set", "plant.dist_magnitude=1e15", "--set", "plant.dist_start=0",
        "--out", str(tmp_path), "--no-plots", "-q",
    )  # fmt: skip
    assert rc == 2, err
    assert "pendulum_pcc: diverged (t = 0 s: plant: " in out and "; 0 of 50 steps of 0.02 s to t = 0 s" in out
    summary = json.loads((tmp_path / "pendulum_pcc_summary.json").read_text())
    assert summary["status"] == "diverged" and summary["steps_done"] == 0 and summary["n_steps"] == 50
    assert (tmp_path / "pendulum_pcc.csv").read_text().count("\n") == 2  # the header and t = 0


# -- Dask as a user deploys it ----------------------------------------------------------------------
@pytest.mark.integration  # a scheduler and two workers from the command line (the default run: LocalCluster)
def test_a_dask_worker_killed_mid_campaign_loses_nothing(tmp_path: Path, reference: Path) -> None:
    """A `dask scheduler` and two `dask worker` processes started from the command line; one
    worker is killed (SIGKILL) while it holds runs: they are resubmitted, every run is stored
    exactly once, and the results equal the local pool's."""
    import psutil

    dask = Path(sys.executable).with_name("dask")
    tmp, env = private_tmp(tmp_path)
    env["PYTHONPATH"] = str(ROOT)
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
        camp = start_campaign(spec, folder, "--scheduler", address, env=env)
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
    # the killed worker's (and, killed at the end, the others') run folders: swept at the next start
    r = softfmu("campaign", str(spec), "--out", str(folder), "--report-only", env=env)
    assert r.returncode == 0, r.stderr
    assert leftovers(tmp) == []


def test_parameter_messages_for_infinite_and_boolean_values() -> None:
    from softfmu.errors import ParameterError
    from softfmu.params import Robot3DParams

    with pytest.raises(ParameterError, match=r"Segment 2: m must be a finite number > 0 kg, got inf\.$"):
        Robot3DParams.uniform(2).replace(m=[1.0, math.inf])
    with pytest.raises(ParameterError, match="m must be a number \\(a Real\\), got the Boolean True"):
        Robot3DParams.uniform(2).replace(m=True)
    with pytest.raises(ParameterError, match=r"Segment 1: m must be > 0 kg, got -1\.$"):
        Robot3DParams.uniform(2).replace(m=[-1.0, 1.0])
