"""Measured trials from CSV: columns, validation with FILE:LINE:COLUMN, deviations as simulated."""

import numpy as np
import pytest
from test_dynamics import FirstOrderShip

from lim.core.base.errors import BadInput
from lim.core.sim.simulate import simulate_commands
from lim.core.study.measured import read_measured_csv

DT = 0.5
K = 400  # 200 s


def simulate(plant, n_dev, delta_dev):
    cmd = np.tile(plant.operating_inputs(), (1, K, 1))
    cmd[0, :, 0] += n_dev
    cmd[0, :, 1] += delta_dev
    out = simulate_commands(plant, cmd, DT, keep_states=True)
    s = out.states[0]
    u = np.concatenate([cmd[0], cmd[0, -1:]])
    return out.t_s, u, s[:, 0], s[:, 1], np.degrees(s[:, 2]), out.deviations[0]


def write(path, trials, header="trial,t,n,delta,x,y,psi"):
    lines = [header]
    for label, (t, u, x, y, psi, _) in trials.items():
        for k in range(t.size):
            values = (u[k, 0], u[k, 1], x[k], y[k], psi[k])
            lines.append(f"{label},{t[k] + 100:.10g}," + ",".join(repr(float(v)) for v in values))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def plant():
    return FirstOrderShip()


@pytest.fixture
def trials(plant):
    k = np.arange(K)
    return {"turns": simulate(plant, 0.0, 10 * np.sign(np.sin(2 * np.pi * k * DT / 60))),
            "speeds": simulate(plant, np.sign(np.sin(2 * np.pi * k * DT / 40)), 0.0),
            "both": simulate(plant, 0.5, 10.0)}


def test_deviations_are_computed_exactly_as_for_simulated_trials(tmp_path, plant, trials):
    f = write(tmp_path / "m.csv", trials)
    got = read_measured_csv(f, plant)
    assert [r.meta["trial"] for r in got] == ["turns", "speeds", "both"]
    assert [r.meta["channel"] for r in got] == ["delta", "n", "both"]
    for r, sim in zip(got, trials.values(), strict=True):
        assert r.source == "measured" and r.spec is None and r.meta["file"] == str(f)
        np.testing.assert_allclose(r.t_s, sim[0], atol=1e-9)
        np.testing.assert_allclose(r.dy, sim[5], atol=1e-9)
        np.testing.assert_allclose(r.du, sim[1] - plant.operating_inputs(), atol=1e-12)


def test_deviation_files_and_a_channel_column(tmp_path, plant, trials):
    t, u, *_, dev = trials["turns"]
    du = u - plant.operating_inputs()
    rows = ["trial,t,dn,ddelta,dx,dy,dpsi,channel"]
    rows += [f"a,{t[k]:g}," + ",".join(repr(float(v)) for v in (*du[k], *dev[k])) + ",both"
             for k in range(t.size)]
    f = tmp_path / "d.csv"
    f.write_text("\n".join(rows))
    (r,) = read_measured_csv(f, plant, deviations=True)
    assert r.meta["channel"] == "both"
    np.testing.assert_allclose(r.dy, dev)


def error_of(path, plant, **kw):
    with pytest.raises(BadInput) as exc:
        read_measured_csv(path, plant, **kw)
    return str(exc.value)


def test_missing_column_nan_and_time_going_backwards_name_file_line_column(tmp_path, plant,
                                                                          trials):
    f = write(tmp_path / "m.csv", {"a": trials["turns"]}, header="trial,t,n,delta,x,y,heading")
    assert error_of(f, plant).startswith(f"{f}:1: psi: missing column")
    f = write(tmp_path / "m.csv", {"a": trials["turns"]})
    text = f.read_text().splitlines()
    text[10] = text[10].replace(text[10].split(",")[5], "nan")
    f.write_text("\n".join(text))
    assert error_of(f, plant).startswith(f"{f}:11:6: y: not a finite number: 'nan'")
    f = write(tmp_path / "m.csv", {"a": trials["turns"]})
    text = f.read_text().splitlines()
    text[20], text[21] = text[21], text[20]
    f.write_text("\n".join(text))
    assert error_of(f, plant).startswith(f"{f}:22:2: t: time does not increase")
    f = write(tmp_path / "m.csv", {"a": trials["turns"]})
    text = f.read_text().splitlines()
    del text[30]
    f.write_text("\n".join(text))
    assert "differs from the trial's step" in error_of(f, plant)


def test_heading_in_radians_or_wrong_units_is_caught(tmp_path, plant, trials):
    t, u, x, y, psi, dev = trials["turns"]
    f = write(tmp_path / "rad.csv", {"a": (t, u, x, y, np.radians(psi), dev)})
    msg = error_of(f, plant)
    assert msg.startswith(f"{f}:2:7: psi:") and "degrees" in msg
    rotated = (t, u, x, y, psi + 45.0, dev)  # heading not along the track
    assert "course over ground" in error_of(write(tmp_path / "r.csv", {"a": rotated}), plant)
    fast = (t, u, x, y, psi * 100, dev)  # e.g. centidegrees
    assert "deg/s" in error_of(write(tmp_path / "c.csv", {"a": fast}), plant)
    wide = (t, u * [1, 10], x, y, psi, dev)  # delta beyond +-35 deg
    assert "outside the actuator range" in error_of(write(tmp_path / "w.csv", {"a": wide}),
                                                    plant)


def test_other_rejections(tmp_path, plant, trials):
    f = write(tmp_path / "m.csv", {"a": trials["turns"], "b": trials["speeds"]})
    lines = f.read_text().splitlines()
    f.write_text("\n".join(lines[:5] + lines[K + 1:K + 5] + lines[5:]))
    assert "not contiguous" in error_of(f, plant)
    assert "at least 1000 needed" in error_of(write(tmp_path / "s.csv", {"a": trials["turns"]}),
                                               plant, min_samples=1000)
    t, u, x, y, psi, dev = trials["turns"]
    still = (t, u * 0 + plant.operating_inputs(), x, y, psi, dev)
    msg = error_of(write(tmp_path / "z.csv", {"a": still}), plant)
    assert "no input leaves the operating point" in msg


def straight(plant, course_deg, dt_s=DT, k=K):
    """A channel-n trial on a straight course: the heading is the course."""
    cmd = np.tile(plant.operating_inputs(), (1, k, 1))
    cmd[0, :, 0] += np.sign(np.sin(2 * np.pi * np.arange(k) * dt_s / 40))
    out = simulate_commands(plant, cmd, dt_s, pose0=(0.0, 0.0, course_deg), keep_states=True)
    s = out.states[0]
    u = np.concatenate([cmd[0], cmd[0, -1:]])
    return out.t_s, u, s[:, 0], s[:, 1], np.degrees(s[:, 2]), out.deviations[0]


@pytest.mark.parametrize("course", [-30.0, -12.0, 8.0, 25.0, 46.0, 170.0])
def test_a_heading_in_radians_is_caught_on_any_straight_course(tmp_path, plant, course):
    t, u, x, y, psi, dev = straight(plant, course)
    assert np.ptp(psi) < 1e-9  # the ship never turns: only the hypothesis test can tell
    read_measured_csv(write(tmp_path / "ok.csv", {"a": (t, u, x, y, psi, dev)}), plant)
    msg = error_of(write(tmp_path / "rad.csv", {"a": (t, u, x, y, np.radians(psi), dev)}),
                   plant)
    assert "in radians" in msg and ":7:" in msg.split(" ")[0]


@pytest.mark.parametrize("course", [12.0, -20.0, 35.0])
def test_a_sign_flipped_heading_near_north_is_caught(tmp_path, plant, course):
    t, u, x, y, psi, dev = straight(plant, course)
    msg = error_of(write(tmp_path / "flip.csv", {"a": (t, u, x, y, -psi, dev)}), plant)
    assert "opposite sign" in msg


@pytest.mark.parametrize("gps_m", [0.1, 0.5, 1.0])
def test_gps_noise_at_1_hz_imports_and_radians_are_still_caught(tmp_path, plant, gps_m):
    rng = np.random.default_rng(int(gps_m * 10))
    t, u, x, y, psi, dev = straight(plant, 30.0, dt_s=1.0, k=300)
    noisy = (t, u, x + gps_m * rng.standard_normal(t.size),
             y + gps_m * rng.standard_normal(t.size), psi + 0.5 * rng.standard_normal(t.size),
             dev)
    (r,) = read_measured_csv(write(tmp_path / "gps.csv", {"a": noisy}), plant)
    assert r.meta["channel"] == "n"
    rad = (*noisy[:4], np.radians(noisy[4]), dev)
    assert "in radians" in error_of(write(tmp_path / "gps-rad.csv", {"a": rad}), plant)


def test_implausible_positions_steps_and_channels_are_refused(tmp_path, plant, trials):
    t, u, x, y, psi, dev = trials["turns"]
    far = write(tmp_path / "far.csv", {"a": (t, u, x + 1e30, y, psi, dev)})
    assert "not a position of a trial" in error_of(far, plant)
    km = write(tmp_path / "km.csv", {"a": (t, u, x * 1000, y * 1000, psi, dev)})
    assert "m/s" in error_of(km, plant) and "metres" in error_of(km, plant)
    slow = write(tmp_path / "slow.csv", {"a": (t * 1e6, u, x, y, psi, dev)})
    assert "is t in seconds" in error_of(slow, plant)
    f = write(tmp_path / "ch.csv", {"a": trials["turns"]}, header="trial,t,n,delta,x,y,psi")
    lines = f.read_text().splitlines()
    f.write_text("\n".join([lines[0] + ",channel"] + [ln + ",n" for ln in lines[1:]]) + "\n")
    msg = error_of(f, plant)
    assert msg.startswith(f"{f}:2:8: channel:") and "'delta' leaves the operating point" in msg


def test_a_utf8_byte_order_mark_is_read(tmp_path, plant, trials):
    f = write(tmp_path / "excel.csv", {"a": trials["turns"]})
    f.write_bytes(b"\xef\xbb\xbf" + f.read_bytes())
    (r,) = read_measured_csv(f, plant)
    assert r.meta["trial"] == "a"


def test_import_memory_is_bounded_by_the_numbers(tmp_path, plant, trials):
    import tracemalloc

    t, u, x, y, psi, dev = trials["speeds"]
    reps = 250  # 100,000 rows
    lines = ["trial,t,n,delta,x,y,psi"]
    for r in range(reps):
        for k in range(t.size):
            lines.append(f"T{r},{t[k]:.10g},{u[k, 0]:.17g},{u[k, 1]:.17g},{x[k]:.17g},{y[k]:.17g},"
                         f"{psi[k]:.17g}")
    f = tmp_path / "big.csv"
    f.write_text("\n".join(lines) + "\n")
    rows = len(lines) - 1
    tracemalloc.start()
    got = read_measured_csv(f, plant)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(got) == reps
    # the results themselves hold ~13 float64 per row; the reading adds 7 + a line number
    assert peak / rows < 400, f"{peak / rows:.0f} bytes per row"
