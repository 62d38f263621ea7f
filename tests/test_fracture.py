"""Staggered fracture solver (docs/theory.md#staggered-scheme): the homogeneous
semi-analytic solution of the
split model on two meshes, irreversibility under unloading, restart, and a crack that
starts in a weak band, runs at a fixed load and breaks the strip. Small meshes only (the
notched plate lives in ``gelshell verify notched-plate`` and benchmarks/notched_plate.py)."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.bcs import Displacement
from gelshell.fracture import FractureModel, FractureOptions, run_fracture
from gelshell.materials import Hydrogel
from gelshell.newton import NewtonOptions
from gelshell.phasefield import PhaseFieldParams, homogeneous_uniaxial_tension
from gelshell.shell.model import Section
from gelshell.geometry.simple import rectangle

L, W, T = 2.0, 0.5, 0.05
MAT = Hydrogel(1.0, 2.17, 1e-3)


def weak_band_strip(separate: tuple[str, str] | None) -> FractureModel:
    """A 40 x 2 strip (L x W, thickness T) pulled along x, with a band of lower Gc around
    x = 1 (part 1) where the crack starts; ``separate`` as for FractureModel."""
    mesh = rectangle(40, 2, L, W)
    xc = mesh.points[mesh.triangles].mean(axis=1)[:, 0]
    mesh = mesh.replace(part=(np.abs(xc - 1.0) < 0.03).astype(np.int64))
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"), Displacement.prescribed("right", x=1.0)]
    fr = {0: PhaseFieldParams(0.15, 0.1), 1: PhaseFieldParams(0.12, 0.1)}
    return FractureModel(mesh, Section(T, MAT), fr, bcs, separate=separate)
FP = PhaseFieldParams(0.15, 0.1)
TIGHT = FractureOptions(newton=NewtonOptions(rtol=1e-11), tol_p=1e-9, tol_r=1e-9,
                        dlam_max=0.1)


def strip_model(nx: int, ny: int, stretch: float, jitter: float = 0.0,
                **kw: object) -> FractureModel:
    mesh = rectangle(nx, ny, L, W, jitter=jitter, seed=1)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"),
           Displacement.prescribed("right", x=(stretch - 1.0) * L)]
    return FractureModel(mesh, Section(T, MAT), kw.pop("fracture", FP), bcs, **kw)


@pytest.mark.parametrize("nx,ny,jitter", [(4, 1, 0.0), (8, 2, 0.3)])
def test_homogeneous_tension_follows_semi_analytic_solution(nx: int, ny: int,
                                                            jitter: float) -> None:
    """Every converged step equals the homogeneous solution of the split model at its
    stretch (the staggered fixed point: p uniform, lateral and thickness stretch at g(p));
    the sampled peak stress is within 1 % of the semi-analytic peak, on either mesh."""
    smax = 1.4
    model = strip_model(nx, ny, smax, jitter)
    res = run_fracture(model, 1.0, n_steps=8, options=TIGHT)
    assert res.completed, res.reason
    lam = res.column("lam")
    s = 1.0 + (smax - 1.0) * lam
    P = res.column("force") / (W * T)
    ref = homogeneous_uniaxial_tension(s, MAT.params(), FP.Gc, FP.l)
    dense = homogeneous_uniaxial_tension(np.linspace(1.0, smax, 2001), MAT.params(),
                                         FP.Gc, FP.l)
    peak = dense["P11"].max()
    assert np.abs(P - ref["P11"]).max() < 1e-6 * peak
    for rec, state, p_ref in zip(res.history, res.states, ref["p"]):
        assert np.ptp(state.p) < 1e-8  # uniform
        assert abs(rec.min_p - p_ref) < 1e-7
    # the run reaches the softening branch and resolves the peak
    k = int(np.argmax(P))
    assert 0 < k < len(P) - 1
    assert abs(P.max() - peak) < 0.01 * peak
    assert ref["p"][k] < 0.9  # damage at the peak is real, not a linear-elastic check


def test_unloading_does_not_heal_and_restart_continues() -> None:
    model = strip_model(8, 2, 1.35, jitter=0.3)
    opts = FractureOptions(newton=NewtonOptions(rtol=1e-10), tol_p=1e-8, tol_r=1e-8,
                           dlam_max=0.2)
    up = run_fracture(model, 1.0, n_steps=5, options=opts)
    assert up.completed and up.state.p.max() < 0.85
    p_max, H_max = up.state.p.copy(), up.state.H.copy()
    down = run_fracture(model, 0.0, n_steps=4, options=opts, state=up.state)
    assert down.completed and down.history[-1].lam == 0.0
    assert down.history[-1].force == pytest.approx(0.0, abs=1e-8 * up.peak.force)
    for st in down.states:
        assert np.array_equal(st.H, H_max)   # the history keeps its maximum
        assert np.all(st.p <= p_max + 1e-15)  # no healing
    gam = down.column("crack_energy")
    assert np.all(gam >= gam[0] * (1 - 1e-12))
    assert not any(r.broken for r in down.history)  # unloading is not breaking
    # reloading retraces the unloading path until the old maximum, then damages further
    re = run_fracture(model, 1.2, n_steps=6, options=opts, state=down.state)
    assert re.completed
    below = [st for st in re.states if st.lam < 1.0 - 1e-9]
    assert len(below) >= 3
    assert all(np.array_equal(st.p, p_max) for st in below)
    at_old = [st for st in re.states if abs(st.lam - 1.0) <= 1e-9]
    assert all(np.abs(st.p - p_max).max() < 1e-8 for st in at_old)  # W+ equal to tol_r
    assert re.state.p.max() < p_max.min() - 1e-3


def test_crack_initiates_in_weak_band_runs_and_breaks(caplog) -> None:
    """A strip with a weaker band at x = 1: the damage localises there, the crack runs
    across at a fixed load and separates left from right (broken)."""
    caplog.set_level("INFO", logger="gelshell.fracture")
    model = weak_band_strip(("left", "right"))
    mesh = model.mesh
    res = run_fracture(model, 1.0, n_steps=10,
                       options=FractureOptions(dlam_max=0.05, dlam_min=1e-3))
    assert res.broken and not res.completed and "broken" in res.reason
    ini = res.initiation
    assert ini is not None
    assert abs(ini.point[0] - 1.0) < 0.03 + 1e-12  # in the weak band
    # the driving-energy peak of the initiation step: the largest H of that step's state,
    # also in the weak band (lower Gc there, the same strain: the H peak is where p drops)
    k = [r.step for r in res.history].index(ini.step)
    H = res.states[k].H
    assert ini.driving_H == pytest.approx(H.max(), rel=1e-12)
    assert ini.driving_vertex == int(np.argmax(H))
    np.testing.assert_allclose(ini.driving_point, mesh.points[ini.driving_vertex])
    assert abs(ini.driving_point[0] - 1.0) < 0.03 + 1e-12
    last = res.history[-1]
    assert last.broken and last.running
    # the run stops in the staggered iteration where the separation is detected: the
    # force is on its way down, the state is recorded as not converged
    assert not last.converged
    assert last.force < 0.5 * res.peak.force and last.force < res.history[-2].force
    assert res.peak.lam < last.lam
    # cracked vertices form the band; away from it the strip keeps the diffuse AT2 damage
    # of the peak (p near 3/4, the homogeneous value at peak stress), no crack
    p = res.state.p
    x = mesh.points[:, 0]
    assert np.all(p[np.abs(x - 1.0) < 1e-9] < 0.05)
    assert p[np.abs(x - 1.0) > 0.5].min() > 0.65
    # bookkeeping of the record
    assert sum(r.stagger_iterations for r in res.history) == res.stagger_iterations
    assert all(r.newton_iterations >= r.stagger_iterations - 1 for r in res.history[1:])
    assert res.dissipated > 0
    # cutbacks: this strip's are all non-contracting or diverging staggered iterations
    # near the peak. Each halves the increment; after the second non-contracting one of an
    # increment (stuck_jump = 2), or where half would be below 2 dlam_min, it is retried at
    # dlam_min (a diverging cut only halves: staggered.DIVERGING)
    cuts = [m for m in caplog.messages if m.startswith("cutback")]
    assert cuts and all("not contracting" in m or "not converged" in m or "diverging" in m
                        for m in cuts)
    per_step: dict[int, list[tuple[float, str]]] = {}
    pending: list[tuple[float, str]] = []
    for m in caplog.messages:
        if m.startswith("cutback"):
            pending.append((float(m.split("lam = ")[1].split()[0]), m))  # the tried load
        elif m.startswith("step ") and pending:
            per_step[int(m.split()[1].rstrip(":"))], pending = pending, []
    assert any(len(c) >= 2 for c in per_step.values())
    dmin = 1e-3
    for step, c in per_step.items():
        stuck = sum("diverging" not in m for _, m in c)
        k = [r.step for r in res.history].index(step)
        lam0 = res.history[k - 1].lam
        half = 0.5 * (c[-1][0] - lam0)  # the last cut increment, halved
        want = dmin if stuck >= 2 or half < 2 * dmin else half
        assert res.history[k].lam - lam0 == pytest.approx(want, rel=1e-4)  # lam: 6 digits


def test_options_are_checked() -> None:
    with pytest.raises(ValueError, match="stuck_jump"):
        FractureOptions(stuck_jump=-1)
    with pytest.raises(ValueError, match="tol_r"):
        FractureOptions(newton=NewtonOptions(rtol=1e-6), tol_r=1e-8)
    with pytest.raises(ValueError, match="crack_threshold"):
        FractureOptions(crack_threshold=1.5)


def test_radial_displacement_monitor_is_the_lame_radial_reaction():
    """A radial displacement condition is monitored by its total radial reaction
    sum_v r_v . e_r(v) against the mean radial displacement. Quarter annulus 1 <= r <= 2
    (plane, symmetry on both cuts), inner rim moved out by delta, outer rim free, no
    damage (huge Gc): (a) 4 x the force matches the Lame plane-stress solution for small
    delta (E, nu of the hydrogel at small strain) within 2 %; (b) conservation: the work
    of the monitored force, integral F d(delta), equals the strain energy."""
    from gelshell.bcs import RadialDisplacement, Symmetry

    flat = rectangle(10, 15, 1.0, 0.5 * np.pi)
    r, th = 1.0 + flat.points[:, 0], flat.points[:, 1]
    mesh = flat.replace(points=np.column_stack([r * np.cos(th), r * np.sin(th),
                                                np.zeros_like(r)]))
    mu, chi, t, delta = 1.0, 2.17, 0.01, 2e-3
    bcs = [RadialDisplacement("left", delta), Symmetry("bottom", (0, 1, 0)),
           Symmetry("top", (1, 0, 0)), Displacement.fixed("all", "z")]
    model = FractureModel(mesh, Section(t, Hydrogel(mu, chi, 1e-3)),
                          PhaseFieldParams(1e6, 0.1), bcs)
    assert model.monitor == "left"
    assert model.describe_monitor() == {"set": "left", "kind": "radial"}
    res = run_fracture(model, lam_end=1.0, n_steps=8,
                       options=FractureOptions(dlam_max=0.125, tol_r=1e-10, tol_p=1e-10,
                                               newton=NewtonOptions(rtol=1e-11)))
    f, d = res.column("force"), res.column("displacement_monitor")
    np.testing.assert_allclose(d, res.column("lam") * delta, rtol=1e-12, atol=1e-15)
    # Lame: u = A r + B / r, sigma_rr(b) = 0, u(a) = delta (plane stress, lambda = chi)
    a, b = 1.0, 2.0
    E = mu * (3 * chi + 2 * mu) / (chi + mu)
    nu = chi / (2 * (chi + mu))
    B = delta / (a * (1 - nu) / ((1 + nu) * b ** 2) + 1 / a)
    srr_a = E / (1 - nu ** 2) * B * (1 - nu) * (1 / b ** 2 - 1 / a ** 2)
    f_lame = -srr_a * 2 * np.pi * a * t
    assert 4 * f[1] / d[1] == pytest.approx(f_lame / delta, rel=0.02)
    work = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(d)))
    assert work == pytest.approx(res.history[-1].strain_energy, rel=1e-3)


def test_callback_sees_step_0_of_a_new_run_and_not_the_state_it_continues_from() -> None:
    """The rule of run_fracture's callback: a run from the unloaded state reports its step
    0 (the same record as history[0]) before the first increment; a run continued from a
    state starts with the next step (the state was reported by the run that made it)."""
    model = strip_model(4, 1, 1.2)
    opts = FractureOptions(dlam_max=0.25)
    seen: list = []
    first = run_fracture(model, 0.5, n_steps=2, options=opts,
                         callback=lambda rec, st: seen.append((rec, st.copy())))
    assert [r.step for r, _ in seen] == [r.step for r in first.history] == [0, 1, 2]
    assert seen[0][0] is first.history[0] and seen[0][1].lam == 0.0
    assert abs(seen[0][0].force) < 1e-12 and seen[0][0].newton_iterations == 0
    for (_, st), kept in zip(seen, first.states):
        assert st.lam == kept.lam and np.array_equal(st.u, kept.u)
    more: list = []
    second = run_fracture(model, 1.0, n_steps=2, options=opts, state=first.state,
                          callback=lambda rec, st: more.append(rec))
    assert second.history[0].step == 2  # the starting state, not passed to the callback
    assert [r.step for r in more] == [r.step for r in second.history[1:]]
    assert more[0].step == 3
    stopped = run_fracture(model, 0.5, n_steps=2, options=opts,
                           callback=lambda rec, st: True)
    assert not stopped.completed and len(stopped.history) == 1


def test_state_round_trips_through_checkpoint_arrays() -> None:
    """FractureState.to_arrays gives the checkpoint's keys; from_arrays reads them back
    (dlam None as NaN), also from a file written as old runs wrote it."""
    import io

    from gelshell.fracture import FractureState

    model = strip_model(4, 1, 1.2)
    st = model.initial_state()
    d = st.to_arrays()
    assert set(d) == {"lam", "u", "p", "H", "step", "dlam", "initiated", "peak_force",
                      "peak_lam"}
    assert np.isnan(d["dlam"])
    back = FractureState.from_arrays({k: np.asarray(v) for k, v in d.items()})
    assert back.dlam is None and back.step == 0 and np.array_equal(back.u, st.u)
    st2 = FractureState(lam=0.3, u=st.u + 1.0, p=st.p * 0.5, H=st.H + 2.0, step=7,
                        dlam=-0.05, initiated=True, peak_force=1.5, peak_lam=0.25,
                        restart={"prev_y": np.arange(3.0), "stalls": np.asarray(2)})
    buf = io.BytesIO()  # as gelshell.results.ResultsFolder.save_checkpoint writes it
    np.savez(buf, **{k: np.asarray(v) for k, v in st2.to_arrays().items()}, rows=8)
    buf.seek(0)
    with np.load(buf) as f:
        back = FractureState.from_arrays({k: f[k] for k in f.files})
    for name in ("lam", "u", "p", "H", "step", "dlam", "initiated", "peak_force",
                 "peak_lam"):
        assert np.array_equal(getattr(back, name), getattr(st2, name)), name
    # the stepping's own state (exact resume) as restart.<key> entries
    assert set(back.restart) == {"prev_y", "stalls"}
    assert np.array_equal(back.restart["prev_y"], np.arange(3.0))


def test_model_reports_its_monitor_and_fracturing_parts() -> None:
    model = strip_model(4, 1, 1.2)
    assert model.describe_monitor() == {"set": "right", "kind": "direction",
                                        "direction": [1.0, 0.0, 0.0]}
    assert model.fracturing_parts() == [0]
    point, cell = model.output_fields(model.initial_state())
    assert point["displacement"].shape == (model.mesh.n_vertices, 3)
    assert set(cell) == {"von_mises_over_mu", "stretch_max", "p_element"}
    two = rectangle(4, 2, L, W)
    two = two.replace(part=(two.points[two.triangles, 1].mean(axis=1) > 0.25).astype(int))
    bcs = [Displacement.fixed("left", "xyz"), Displacement.prescribed("right", x=0.1)]
    model = FractureModel(two, Section(T, MAT), {0: None, 1: FP}, bcs)
    assert model.fracturing_parts() == [1]


def test_phase_field_enters_the_problem_as_a_new_problem() -> None:
    """ShellProblem.with_phase shares the model and the external work and leaves the
    problem it was made from as it was (no hidden state)."""
    model = strip_model(4, 1, 1.2)
    base = model.problem
    pe = np.full(model.mesh.n_triangles, 0.5)
    damaged = base.with_phase(pe)
    assert base.p_elem is None and damaged.p_elem is pe
    assert damaged.model is base.model and damaged.external is base.external
    u = model.amap.expand(np.zeros(model.amap.n_free), 1.0)
    assert damaged.energy(u, 1.0) < base.energy(u, 1.0)


def test_max_steps_ends_the_run_where_the_uninterrupted_one_is() -> None:
    """``max_steps`` stops the run, not completed, at that step number; continued with a
    larger limit the run takes exactly the uninterrupted run's next steps (the step count
    is the run's own, from the unloaded state, not the continuation's)."""
    model = strip_model(4, 1, 1.2)
    opts = FractureOptions(newton=NewtonOptions(rtol=1e-10), tol_p=1e-8, tol_r=1e-8,
                           dlam_max=0.2)
    full = run_fracture(model, 1.0, n_steps=5, options=opts)
    assert full.completed and len(full.history) - 1 >= 4
    cut = run_fracture(model, 1.0, n_steps=5, options=opts, max_steps=2)
    assert not cut.completed and "2 steps (solver.max_steps)" in cut.reason
    assert [r.step for r in cut.history] == [0, 1, 2]
    more = run_fracture(model, 1.0, n_steps=5, options=opts, state=cut.state, max_steps=3)
    assert [r.step for r in more.history] == [2, 3] and not more.completed
    assert more.history[-1].lam == full.history[3].lam
    assert more.history[-1].force == full.history[3].force  # the same step, bit for bit
