"""Rigid obstacles and contact (gelshell.contact, docs/contact.md): Reissner's point-load
stiffness of a thin sphere pressed by a plate, independence of the penalty, unloading,
frictionless and rough sliding, the [[obstacle]] table."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.bcs import Clamp, build_constraints
from gelshell.config import ConfigError
from gelshell.contact import (PENALTY, Contact, Obstacle, obstacle_from_config,
                              solve_contact_path)
from gelshell.geometry.simple import rectangle
from gelshell.problem import ShellProblem
from gelshell.shell.model import Section, ShellModel
from gelshell.verify.contact import reissner_force, sphere_plate
from gelshell.verify.obstacle import linear_material

D = 1e-4  # plate approach 0.01 t (delta << t)


def test_sphere_plate_reissner_within_5_percent():
    """A full sphere t/R = 0.01 pressed by a frictionless plate: F = 4 E t^2 delta / (R
    sqrt(3 (1 - nu^2))) within 5 % (16 x 16 octant, graded), the plate touches only the
    pole, nothing penetrates, no tangential force."""
    r = sphere_plate(16, [D, 2 * D], grade=2.5)
    ratio = r.force / np.array([reissner_force(d) for d in r.delta])
    assert np.all(np.abs(ratio - 1.0) < 0.05), ratio
    assert abs(ratio[1] / ratio[0] - 1.0) < 0.01  # linear in delta
    assert np.all(r.in_contact == 1)
    assert r.min_gap.min() > -1e-6                # tolerance 1e-6 t
    assert np.all(np.abs(r.tangential) <= 1e-9 * np.abs(r.force))


def test_dimpled_sphere_takes_the_mirror_buckled_branch():
    """A sphere with an initial inward dimple of 0.5 t at the pole, pressed by 1-4 t,
    inverts its cap (the mirror-buckled branch): the pole leaves the plate by about the
    approach (the mirror image of the cap lies delta below the plate) and the contact is
    a ring, fewer vertices than the perfect sphere's disc at half the approach, whose
    pole stays pressed on the plate (16 x 16 octant; ~5 s CPU). (A perfect sphere pressed
    from 2 t to 4 t in one level lands on the inverted branch too, measured: the flattened
    branch of the fine load paths is not the only equilibrium; docs/contact.md.)"""
    t = 0.01
    flat = sphere_plate(16, [t, 2 * t])
    dimpled = sphere_plate(16, [t, 2 * t, 3 * t, 4 * t], dimple=0.5)
    assert np.all(np.abs(flat.pole_gap) < 1e-5)          # in contact (tolerance 1e-6 t)
    assert dimpled.pole_gap[-1] > 0.6 * 4                # off the plate by ~delta / t
    assert dimpled.pole_gap[-1] > dimpled.pole_gap[-2] + 0.5
    assert dimpled.in_contact[-1] < flat.in_contact[-1]  # a ring, not a disc
    assert np.all(dimpled.min_gap > -1e-6)


@pytest.mark.slow
def test_mirror_buckled_force_grows_as_the_square_root_of_the_approach():
    """The dimpled sphere on a finer mesh (48 x 48, grade 2; 40 levels of 0.25 t to 10 t,
    ~11 min loaded): the force on the mirror-buckled branch grows as delta^m with m within
    0.15 of 1/2 over delta = 3 ... 10 t (Pogorelov's sqrt(delta); measured 0.48, 0.57
    over 2 ... 10 t: docs/contact.md), while the perfect sphere's flattened branch
    stiffens (m > 1.3; measured 1.54)."""
    t = 0.01
    d = np.arange(0.25, 10.0 + 1e-9, 0.25) * t
    r = sphere_plate(48, d, dimple=0.5)
    m = r.delta >= 3 * t - 1e-12
    slope = np.polyfit(np.log(r.delta[m]), np.log(r.force[m]), 1)[0]
    assert abs(slope - 0.5) < 0.15, slope
    assert np.all(r.pole_gap[r.delta >= 4 * t] > 2.0)
    flat = sphere_plate(24, d[(d >= 2 * t) & (d <= 5 * t) | (d < 2 * t)])
    mf = flat.delta >= 2 * t
    assert np.polyfit(np.log(flat.delta[mf]), np.log(flat.force[mf]), 1)[0] > 1.3


def test_answer_does_not_depend_on_the_penalty():
    """The augmented Lagrangian's fixed point is the constrained equilibrium: a 100-fold
    change of the penalty changes the force by no more than the multiplier tolerance,
    while the first (penalty-only) solve's penetration differs by about that factor."""
    a = sphere_plate(8, [D], penalty=10.0, grade=2.5)
    b = sphere_plate(8, [D], penalty=1000.0, grade=2.5)
    assert abs(a.force[0] / b.force[0] - 1.0) < 1e-5
    assert a.uzawa[0] >= b.uzawa[0]  # a smaller penalty needs more updates


def test_unloading_opens_the_contact_and_the_force_returns_to_zero():
    """The plate moves back: the force retraces the loading branch (elastic), and once
    the plate is above the pole the contact is open, the force is zero and the shell is
    back in its reference state (the gap is the plate's lift)."""
    r = sphere_plate(8, [0.5 * D, D, 2 * D, D, 0.5 * D, -D], grade=2.5)
    assert r.force[3] == pytest.approx(r.force[1], rel=1e-6)
    assert r.force[4] == pytest.approx(r.force[0], rel=1e-6)
    assert r.force[5] == 0.0 and r.in_contact[5] == 0
    assert r.min_gap[5] == pytest.approx(D / 0.01, rel=1e-6)


def test_frictionless_plate_sliding_changes_nothing():
    """A frictionless plane slid along itself (a second stage of its path, along x)
    exerts the same normal force as before the slide and no tangential force."""
    from gelshell.bcs import Symmetry
    from gelshell.verify.contact import octant_sphere_mesh

    mesh = octant_sphere_mesh(8, 2.5)
    bcs = [Symmetry(s, n) for s, n in (("sym_x", (1.0, 0, 0)), ("sym_y", (0, 1.0, 0)),
                                       ("sym_z", (0, 0, 1.0)))]
    mirror, amap = build_constraints(mesh, bcs)
    sec = Section(0.01, linear_material(1.0, 0.3))
    model = ShellModel(mesh, sec, mirror_edges=mirror)
    K0 = model.energy_gradient_hessian(np.zeros(model.n_dof))[2]
    plate = Obstacle("plate", point=(0, 0, 1.005), normal=(0, 0, -1.0),
                     path=((0, 0, -D), (0.3, 0.0, -D)))
    contact = Contact.build(mesh, {0: sec}, [plate], K0)
    problem = ShellProblem(model, contact=contact)
    steps = solve_contact_path(problem, amap, [0.5, 1.0])
    f = [contact.obstacle_forces(amap.expand(s.y, s.lam), s.lam, s.state)[0] for s in steps]
    assert f[1]["normal"] == pytest.approx(f[0]["normal"], rel=1e-8)
    assert f[1]["tangential"] <= 1e-9 * f[1]["normal"]


def _indented_sheet(rough: bool, slide: float, bonded: bool = False,
                    lift: float | None = None, penalty: float = PENALTY,
                    depth: float = 0.02):
    """A clamped flat 1 x 1 sheet (t = 0.05) pressed at its centre by a rigid sphere of
    radius 0.5 by ``depth``, then slid by ``slide`` along x (and, with ``lift``, moved to the
    height ``lift`` above its start: a third stage; levels 0.25 ... 1 of the path, or
    1/6 ... 1 with the lift); ``penalty`` the contact's penalty factor."""
    mesh = rectangle(12, 12, 1.0, 1.0)
    t = 0.05
    bcs = [Clamp(s) for s in ("left", "right", "bottom", "top")]
    mirror, amap = build_constraints(mesh, bcs)
    sec = Section(t, linear_material(1.0, 0.3))
    model = ShellModel(mesh, sec, mirror_edges=mirror)
    K0 = model.energy_gradient_hessian(np.zeros(model.n_dof))[2]
    path: tuple = ((0.0, 0.0, -depth), (slide, 0.0, -depth))
    lams = [0.25, 0.5, 0.75, 1.0]
    if lift is not None:
        path += ((slide, 0.0, lift),)
        lams = [k / 6 for k in range(1, 7)]
    ball = Obstacle("ball", "sphere", point=(0.5, 0.5, 0.5 + t / 2), radius=0.5,
                    rough=rough, bonded=bonded, path=path)
    contact = Contact.build(mesh, {0: sec}, [ball], K0, penalty=penalty)
    problem = ShellProblem(model, contact=contact)
    steps = solve_contact_path(problem, amap, lams)
    return mesh, model, amap, problem, contact, steps


def test_rough_sliding_carries_a_tangential_force_in_equilibrium():
    """A rough sphere pressed into a clamped sheet and slid along x drags the sheet: the
    tangential force on the sheet points along the slide, the stuck vertices move with
    the sphere (no slip beyond the tolerance), and the clamps' reactions balance the
    contact force (global equilibrium). Frictionless, the same slide gives a far smaller
    tangential force (only from the inclined normals of the curved indenter)."""
    mesh, model, amap, problem, contact, steps = _indented_sheet(True, 0.004)
    s = steps[-1]
    u = amap.expand(s.y, s.lam)
    rep = contact.obstacle_forces(u, s.lam, s.state)[0]
    F = rep["force"]
    assert F[0] > 0.1 * abs(F[2]) and F[2] < 0
    assert s.state.stuck.any()
    # global equilibrium: the clamps' reactions balance the contact force (the shell's
    # internal forces at the clamped vertices sum to minus the force at the contact)
    r = model.energy_gradient(u)[1]
    reac = model.dofs.displacements(amap.reactions(r))
    held = np.unique(np.concatenate([mesh.vertex_set(s) for s in
                                     ("left", "right", "bottom", "top")]))
    # (normal: to 1e-6; tangential to 1e-3: the clamps' director slots are planes fixed in
    # space, so the energy is not exactly translation invariant and they carry 8e-4 of
    # the tangential force; measured)
    R = reac[held].sum(axis=0)
    assert R[2] == pytest.approx(-F[2], rel=1e-6)
    assert np.allclose(R[:2], -F[:2], rtol=1e-3, atol=1e-3 * abs(F[0]))
    # stuck vertices: their position relative to the sphere is the anchor
    x = mesh.points[contact.v] + model.dofs.displacements(u)[contact.v]
    T = contact.obstacles[0].translation(s.lam)
    st = s.state.stuck
    slip = x[st] - T - s.state.anchor[st]
    assert np.abs(slip[:, :2]).max() < 1e-5 * 0.05
    _, _, amap2, _, contact2, steps2 = _indented_sheet(False, 0.004)
    s2 = steps2[-1]
    rep2 = contact2.obstacle_forces(amap2.expand(s2.y, s2.lam), s2.lam, s2.state)[0]
    assert abs(rep2["force"][0]) < 0.2 * F[0]


def test_bonded_contact_drags_and_pulls_without_lift_off():
    """A bonded sphere (adhesive contact) pressed into the clamped sheet, slid along x and
    then lifted 0.01 above its start: while pressed and slid it drags the sheet as a
    rough one does (tangential force along the slide, the clamps' reactions balance the
    contact force); lifted, no bonded vertex leaves it (the same vertices stay stuck, at
    their anchors to the tolerance, none penetrates) and it pulls the sheet up (the
    force on the sheet points up, where a frictionless sphere's would be zero)."""
    mesh, model, amap, problem, contact, steps = _indented_sheet(False, 0.004, True, 0.01)
    t = 0.05
    slid, lifted = steps[3], steps[5]  # end of the slide (lam = 2/3), end of the lift
    for s in steps:
        u = amap.expand(s.y, s.lam)
        assert contact.gaps(u, s.lam).min() > -1e-6 * t
        x = mesh.points[contact.v] + model.dofs.displacements(u)[contact.v]
        st = s.state.stuck
        slip = x[st] - contact.obstacles[0].translation(s.lam) - s.state.anchor[st]
        assert np.abs(slip).max() < 1e-6 * t  # all three directions held
    held = np.unique(np.concatenate([mesh.vertex_set(b) for b in
                                     ("left", "right", "bottom", "top")]))

    def reaction(u):  # the clamps' reactions (the shell's internal forces there)
        r = model.energy_gradient(u)[1]
        return model.dofs.displacements(amap.reactions(r))[held].sum(axis=0)

    u = amap.expand(slid.y, slid.lam)
    F = contact.obstacle_forces(u, slid.lam, slid.state)[0]["force"]
    assert F[0] > 0.1 * abs(F[2]) and F[2] < 0
    R = reaction(u)  # tangential to 1e-3 as in the rough test (the clamps' director slots)
    assert R[2] == pytest.approx(-F[2], rel=1e-6)
    assert np.allclose(R[:2], -F[:2], rtol=1e-3, atol=1e-3 * abs(F[0]))
    u = amap.expand(lifted.y, lifted.lam)
    G = contact.obstacle_forces(u, lifted.lam, lifted.state)[0]
    assert G["force"][2] > 0 and G["normal"] < 0  # it pulls
    assert np.array_equal(lifted.state.stuck, slid.state.stuck) and slid.state.stuck.any()
    assert G["in_contact"] == int(slid.state.stuck.sum())
    assert reaction(u)[2] == pytest.approx(-G["force"][2], rel=1e-6)


def test_bonded_anchors_do_not_depend_on_the_solver_path():
    """The bonded sphere of the test above pressed deeper (by t: five vertices bond), slid
    and lifted, with penalties 10 and 1000: the solver's iterates differ (the first solve
    of each level penetrates 100x deeper at 10, and the levels need 36 multiplier updates
    against 19), but a pair bonds at an accepted level (:meth:`Contact.bond`), so the
    bonded sets are the same at every level, the anchors agree to the Uzawa gap tolerance
    (1e-6 t) and the forces to its multiplier tolerance (1e-6). Measured: anchors to
    2e-12 t, forces to 4e-8; with the anchors set in the Uzawa update in which a pair
    first presses (the rule before session 13) the same paths gave anchors 3.1e-5 t and
    forces 1.3e-4 apart, so this test fails on that rule."""
    t = 0.05
    runs = [_indented_sheet(False, 0.004, True, 0.01, penalty=pen, depth=t)
            for pen in (10.0, 1000.0)]
    (_, _, amap, _, ca, sa), (_, _, _, _, cb, sb) = runs
    assert sum(s.uzawa for s in sa) > sum(s.uzawa for s in sb)  # other iterates
    for a, b in zip(sa, sb):
        np.testing.assert_array_equal(a.state.stuck, b.state.stuck)
        st = a.state.stuck
        assert np.abs(a.state.anchor[st] - b.state.anchor[st]).max() < 1e-6 * t
        fa = ca.obstacle_forces(amap.expand(a.y, a.lam), a.lam, a.state)[0]["force"]
        fb = cb.obstacle_forces(amap.expand(b.y, b.lam), b.lam, b.state)[0]["force"]
        assert np.linalg.norm(fa - fb) <= 1e-6 * np.linalg.norm(fa)
    assert sa[-1].state.stuck.sum() > 1  # more than the first touch bonded


def test_bonding_keeps_the_accepted_state_in_equilibrium():
    """:meth:`Contact.bond` at a converged frictionless level of the bonded sphere (the
    pairs pressing there not bonded yet) bonds exactly the pressing pairs, anchored on
    the contact face, and leaves every pair's force and the energy's gradient unchanged
    (to the round-off of the anchor, rho times a few ulps of the positions, |x| <= 1.5):
    the accepted state stays an equilibrium; a second call changes nothing."""
    mesh, model, amap, problem, contact, steps = _indented_sheet(False, 0.0, True, depth=0.05)
    s = steps[1]  # the end of the press (lam 0.5)
    u = amap.expand(s.y, s.lam)
    # the level before bonding: undo the bonds of the pairs that bonded at its end
    before = s.state.copy()
    fresh = before.stuck & ~steps[0].state.stuck
    assert fresh.sum() > 1
    before.stuck[fresh] = False
    before.anchor[fresh] = 0.0
    before.mu_t[fresh] = 0.0
    after = contact.bond(u, s.lam, before)
    np.testing.assert_array_equal(after.stuck, s.state.stuck)
    f0, f1 = contact.pair_forces(u, s.lam, before), contact.pair_forces(u, s.lam, after)
    ulp = 1e-15 * contact.rho.max()  # (measured: 3e-16 of forces up to 2.5e-6)
    np.testing.assert_allclose(f1, f0, rtol=0, atol=ulp)
    g0 = contact.energy_gradient(u, s.lam, before)[1]
    g1 = contact.energy_gradient(u, s.lam, after)[1]
    np.testing.assert_allclose(g1, g0, rtol=0, atol=ulp)
    g = contact.gaps(u, s.lam)
    assert np.abs(g[fresh]).max() < 1e-6 * 0.05  # on the face to the tolerance
    assert contact.bond(u, s.lam, after) is after


def test_only_the_obstacles_vertex_set_touches_it():
    """An obstacle's ``set`` names the vertices that may touch it (default: all): the
    sphere of the indented sheet restricted to the vertices with x < 0.5 holds those out
    (no penetration beyond the tolerance) and lets the others (the column x = 0.5 under
    its lowest point among them) pass into it (the gaps of all vertices measured with an
    unrestricted copy of the obstacle), and presses less than the unrestricted sphere."""
    mesh = rectangle(12, 12, 1.0, 1.0)
    half = np.flatnonzero(mesh.points[:, 0] < 0.5 - 1e-9)
    mesh = mesh.replace(vertex_sets={**mesh.vertex_sets, "half": half})
    t = 0.05
    mirror, amap = build_constraints(mesh, [Clamp(s) for s in ("left", "right", "bottom",
                                                               "top")])
    sec = Section(t, linear_material(1.0, 0.3))
    model = ShellModel(mesh, sec, mirror_edges=mirror)
    K0 = model.energy_gradient_hessian(np.zeros(model.n_dof))[2]

    def ball(vset):
        return Obstacle("ball", "sphere", point=(0.5, 0.5, 0.5 + t / 2), radius=0.5,
                        path=((0.0, 0.0, -0.02),), set=vset)

    everyone = Contact.build(mesh, {0: sec}, [ball(None)], K0)
    some = Contact.build(mesh, {0: sec}, [ball("half")], K0)
    np.testing.assert_array_equal(np.sort(some.v), half)
    np.testing.assert_array_equal(everyone.v, np.arange(mesh.n_vertices))
    forces = []
    for c in (everyone, some):
        (s,) = solve_contact_path(ShellProblem(model, contact=c), amap, [1.0])
        u = amap.expand(s.y, s.lam)
        forces.append(c.obstacle_forces(u, s.lam, s.state)[0]["normal"])
        g = everyone.gaps(u, s.lam)  # every vertex against the same sphere
        assert g[c.v].min() > -1e-6 * t
    outside = np.setdiff1d(np.arange(mesh.n_vertices), half)
    assert g[outside].min() < -0.2 * 0.02  # the last solve: the restricted sphere's
    assert 0 < forces[1] < forces[0]


def test_obstacle_table():
    ob = obstacle_from_config(0, {"name": "top", "shape": "plane", "point": [0, 0, 1],
                                  "normal": [0, 0, -1], "friction": "rough",
                                  "path": [[0, 0, -0.1], [0.1, 0, -0.1]], "at": [0.5, 1]})
    assert ob.rough and ob.translation(0.75).tolist() == pytest.approx([0.05, 0, -0.1])
    assert ob.translation(0.25).tolist() == pytest.approx([0, 0, -0.05])
    assert obstacle_from_config(0, ob.to_config()) == ob
    glue = obstacle_from_config(0, {"name": "g", "shape": "plane", "point": [0, 0, 1],
                                    "normal": [0, 0, 1], "friction": "bonded"})
    assert glue.bonded and not glue.rough
    assert obstacle_from_config(0, glue.to_config()) == glue
    with pytest.raises(ConfigError, match="friction"):
        obstacle_from_config(0, {"name": "g", "shape": "plane", "point": [0, 0, 1],
                                 "normal": [0, 0, 1], "friction": "sticky"})
    with pytest.raises(ConfigError, match="radius"):
        obstacle_from_config(1, {"name": "b", "shape": "sphere", "point": [0, 0, 0]})
    with pytest.raises(ConfigError, match="obstacle\\[2\\]"):
        obstacle_from_config(2, {"name": "b", "shape": "plane", "point": [0, 0, 0],
                                 "normal": [0, 0, 1], "colour": 1})


def test_obstacle_penalty_key_reaches_the_contact_pairs():
    """``[[obstacle]] penalty`` sets rho = penalty x the reference diagonal stiffness of
    that obstacle's pairs only (the others keep the Contact's default); it survives the
    config round trip, reaches the run's Contact through load_config and build_model,
    and a penalty <= 0 is a one-line ConfigError naming the key."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.run import build_mesh, build_model

    table = {"name": "top", "shape": "plane", "point": [0, 0, 1], "normal": [0, 0, -1],
             "penalty": 7}
    ob = obstacle_from_config(0, table)
    assert ob.penalty == 7.0 and obstacle_from_config(0, ob.to_config()) == ob
    other = Obstacle("bottom", "plane", point=(0, 0, -1), normal=(0, 0, 1))
    mesh = rectangle(2, 2, 1.0, 1.0)
    stiff = np.linspace(1.0, 2.0, mesh.n_vertices)
    c = Contact(mesh, [ob, other], np.full(mesh.n_vertices, 0.01), stiff)
    np.testing.assert_array_equal(c.rho[c.ob == 0], 7.0 * stiff[c.v[c.ob == 0]])
    np.testing.assert_array_equal(c.rho[c.ob == 1], PENALTY * stiff[c.v[c.ob == 1]])
    for bad in (0, -1.0, True, "big", float("inf")):
        with pytest.raises(ConfigError, match=r"obstacle\[3\]\.penalty = .*> 0"):
            obstacle_from_config(3, {**table, "penalty": bad})
    with pytest.raises(ValueError, match="penalty must be > 0"):
        Obstacle("o", penalty=0.0)
    cfg = load_config(example_path("capsule-compression"),
                      ["geometry.params.size=0.1", "obstacle[0].penalty=7"])
    model = build_model(cfg, build_mesh(cfg))
    K0 = model.shell.energy_gradient_hessian(np.zeros(model.shell.n_dof))[2]
    diag = np.abs(K0.diagonal())[:3 * model.mesh.n_vertices].reshape(-1, 3).max(axis=1)
    np.testing.assert_allclose(model.contact.rho, 7.0 * diag[model.contact.v], rtol=1e-12)


@pytest.fixture(scope="module")
def plates_run():
    """capsule-compression (plates) on a coarse mesh (h = 0.1 R), three steps: (result,
    model, config, step 2's state arrays as the run's checkpoint takes them). One run for
    the two tests below."""
    ck, checkpoint = _arrays_at(2)
    res, _, cfg, model = _capsule_run("capsule-compression", [
        "geometry.params.size=0.1", "solver.lam_end=0.05625", "solver.steps=3",
        "solver.dlam_max=0.01875"], checkpoint)
    return res, model, cfg, ck


def test_capsule_plates_config_contact_grows_and_resume_continues_exactly(plates_run):
    """capsule-compression (plates) on a coarse mesh (h = 0.1 R), three steps: the plate's
    force and its contact region grow, nothing penetrates by more than the tolerance
    (1e-6 t), the history has the obstacle's columns, and a run continued from the
    checkpoint arrays of step 1 (the multipliers are part of the state) reproduces
    steps 2-3 (~10 s)."""
    from gelshell.fracture import FractureState, run_fracture
    from gelshell.run import _options, _row

    res, model, cfg, _ = plates_run
    opts = _options(cfg)
    f = res.column("force")
    n_in = [r.obstacles["plate"][4] for r in res.history]
    assert np.all(np.diff(f) > 0) and n_in[-1] > n_in[1] >= 1
    t = cfg.parts[0].thickness
    for st in res.states:
        assert model.contact.gaps(st.u, st.lam).min() > -1e-6 * t
    point, _ = model.output_fields(res.states[-1])  # the ParaView series' contact region
    assert point["contact"].sum() == n_in[-1] and point["contact_pressure"].max() > 0
    row = _row(res.history[-1])
    assert row["obstacle_plate_force"] == pytest.approx(f[-1])
    assert row["obstacle_plate_normal"] == pytest.approx(f[-1])  # pressing along -z
    assert row["obstacle_plate_tangential"] <= 1e-9 * f[-1]
    assert row["obstacle_plate_travel"] == pytest.approx(0.3 * res.history[-1].lam)
    ck = {k: np.asarray(v) for k, v in res.states[1].to_arrays().items()}
    again = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts,
                         state=FractureState.from_arrays(ck))
    # to the staggered tolerance tol_r = 1e-4 (the uninterrupted run starts step 2 from
    # the secant predictor, the continued one from the state: measured 4e-6); without the
    # multipliers (penalty only) the force would be off by ~1/penalty
    np.testing.assert_allclose(again.column("force")[1:], f[2:], rtol=1e-4)


def test_capsule_plates_run_continued_from_its_last_state_is_bit_for_bit(plates_run):
    """A run cut at step 2 and continued from its state there (restart entries
    included, as a checkpoint holds them) takes the uninterrupted run's steps bit for bit:
    the cached tangent is rebuilt at the contact multipliers it was assembled at
    (restart ``tan_contact_*``; rebuilt without them the coarse capsule's resumed run
    went to another branch, docs/results.md#exact-resume) (the run of the test above,
    its step 2's arrays taken in the run's callback as the checkpoint writer takes them)."""
    from gelshell.fracture import FractureState, run_fracture
    from gelshell.run import _options

    full, model, cfg, ck = plates_run
    opts = _options(cfg)
    assert int(ck["step"]) == 2 and any(k.startswith("restart.tan_contact_") for k in ck)
    more = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts,
                        state=FractureState.from_arrays(ck))
    assert [r.step for r in more.history] == [2, 3]
    # (rebuilt without the multipliers: step 3's force 8.691347e-6 instead of 8.691277e-6)
    np.testing.assert_array_equal(more.column("force"), full.column("force")[2:])
    np.testing.assert_array_equal(more.state.u, full.state.u)


@pytest.fixture(scope="module")
def shear_squeeze():
    """capsule-shear (bonded plates, half-turn cut) on a coarse quarter (h = 0.14 R), the
    default squeeze and a little slide (lam_end 0.32, 2 steps, dlam_max 0.15; measured:
    steps at lam 0.15, 0.3 (the end of the squeeze), 0.32): (result, mesh, config, model,
    step 1's state arrays as the run's checkpoint takes them). One run for the two tests below
    (the resume and the squeeze's pre-damage: ~10 s CPU each on their own)."""
    ck, checkpoint = _arrays_at(1)
    res, mesh, cfg, model = _capsule_run("capsule-shear", [
        "geometry.params.size=0.14", "solver.lam_end=0.32", "solver.steps=2",
        "solver.dlam_max=0.15"], checkpoint)
    return res, mesh, cfg, model, ck


def test_capsule_shear_bonded_run_continued_from_its_last_state_is_bit_for_bit(shear_squeeze):
    """capsule-shear (bonded plates, half-turn cut) on a coarse quarter (h = 0.14 R): a run
    cut in the squeeze (step 1's state arrays, as the run's checkpoint takes them) and
    continued from them takes the uninterrupted run's remaining steps, into the slide,
    bit for bit: the force, u, p and the whole contact state (the bonded set, its anchors
    and multipliers), so the bonded pairs and their anchors are part of the restart, and
    so are the pairs that press at the cut and bond at the next increment's start
    (gelshell.contact.Contact.bond: derived from the saved multipliers and u)."""
    from gelshell.fracture import FractureState, run_fracture
    from gelshell.run import _options

    # (measured: steps at lam 0.15, 0.3 (the end of the squeeze), 0.32 (a slide of
    # 0.0075 R); the pole bonded at the cut and 7 vertices pressing there, 33 bonded at
    # the end)
    full, mesh, cfg, model, ck = shear_squeeze
    assert full.completed and full.history[-1].lam > 0.3  # into the slide
    opts = _options(cfg)
    assert ck["contact_stuck"].any() and float(ck["lam"]) < 0.3  # bonded, in the squeeze
    pending = model.contact.bonded & ~ck["contact_stuck"] & (ck["contact_lam_n"] > 0)
    assert pending.any()  # pairs that bond when the run goes on
    more = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts,
                        state=FractureState.from_arrays(ck))
    assert [r.step for r in more.history] == [r.step for r in full.history[1:]]
    np.testing.assert_array_equal(more.column("force"), full.column("force")[1:])
    assert full.column("force")[-1] > 0  # the plate drags along the slide
    a, b = more.state, full.state
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.p, b.p)
    for k in ("stuck", "anchor", "lam_n", "mu_t"):
        np.testing.assert_array_equal(getattr(a.contact, k), getattr(b.contact, k))
    # the continued steps bond more vertices (the bonded set is not frozen at the cut)
    assert b.contact.stuck.sum() > ck["contact_stuck"].sum() + pending.sum()


def _first_ring_rim(mesh, name: str) -> np.ndarray:
    """(k, 3) the rim of a first-ring hole (hole_0 at azimuth 45 deg on the slide's
    leading side +x, hole_12 at 135 deg on the trailing side)."""
    return mesh.points[mesh.vertex_sets[name]]


def test_capsule_shear_deep_squeeze_damages_the_first_ring_of_holes(shear_squeeze):
    """The default squeeze of capsule-shear (0.11 R, up to lam = 0.3) on a coarse quarter
    (h = 0.14 R; the run of the resume test above, at its last step of the squeeze, lam
    0.3): the contact region (bonded, or pressing and bonded from the next increment on:
    Contact.in_contact) has reached the first ring of holes (such a vertex within l of
    hole_0's rim) and the least intact vertex is on
    the rim of a first-ring hole, the two (hole_0, hole_12: mirror images about x = 0,
    which the squeeze does not tell apart) equally damaged: the pre-damage from which the
    slide cracks a hole (docs/seed_devices.md; the shallow squeeze of session 9 leaves
    the least intact vertex inside the bonded region: the +x edge test below). Which of
    the two holes the slide then cracks needs h < l (the slow test). (Measured: 33
    vertices in contact, one 0.72 l from hole_0's rim, min p 0.62 on a first-ring rim, p
    alike to 3e-11; session 12, bonding at iterates, in four steps: 0.70 l, 0.58, 2e-15.)"""
    res, mesh, cfg, model, _ = shear_squeeze
    assert res.completed
    k = max(i for i, r in enumerate(res.history) if r.lam <= 0.3)  # the squeeze's end
    assert res.history[k].lam > 0.299  # (the slide starts at lam = 0.3)
    l = cfg.parts[0].l
    st, rec = res.states[k], res.history[k]
    bonded = mesh.points[model.contact.v[model.contact.in_contact(st.contact)]]
    r0, r12 = _first_ring_rim(mesh, "hole_0"), _first_ring_rim(mesh, "hole_12")
    gap = np.linalg.norm(bonded[:, None, :] - r0[None, :, :], axis=2).min()
    assert gap < l
    x = np.asarray(rec.min_p_point)
    assert min(np.linalg.norm(r - x, axis=1).min() for r in (r0, r12)) < 0.5 * l
    p0 = st.p[mesh.vertex_sets["hole_0"]].min()
    p12 = st.p[mesh.vertex_sets["hole_12"]].min()
    assert rec.min_p < 0.8 and abs(p0 - p12) < 1e-2  # damaged, alike


@pytest.mark.parametrize("size", [0.14])
def test_monolithic_scheme_updates_the_multipliers_as_the_staggered_one(size):
    """The monolithic scheme with contact (Uzawa updates between its Newton solves)
    reaches the staggered scheme's contact force at the same load (to the staggered
    tolerance tol_r = 1e-4; measured 1e-7 at h = 0.1), and nothing penetrates."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    out = {}
    for scheme in ("staggered", "monolithic"):
        cfg = load_config(example_path("capsule-compression"),
                          [f"geometry.params.size={size}", "solver.lam_end=0.025",
                           "solver.steps=1", f"solver.scheme={scheme}"])
        mesh = build_mesh(cfg)
        model = build_model(cfg, mesh)
        res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, _options(cfg))
        assert res.completed
        t = cfg.parts[0].thickness
        assert model.contact.gaps(res.state.u, res.state.lam).min() > -1e-6 * t
        out[scheme] = res.history[-1].force
    assert out["monolithic"] == pytest.approx(out["staggered"], rel=1e-4)
    assert out["staggered"] > 0


def test_monolithic_scheme_with_bonded_plates_and_the_half_turn_cut_gives_the_staggered_answer():
    """capsule-shear (bonded plates, half-turn cut) on a coarse quarter (h = 0.14 R), the
    start of the squeeze in the same four increments of 0.01 (lam <= 0.04, tol_r =
    1e-6) by both schemes: both take exactly those increments, and at every load level
    the bonded sets are the same, the anchors agree to the Uzawa gap tolerance (1e-6 t),
    nothing penetrates, and the plate's normal force agrees to 1e-4 and its tangential
    force (the bonded patch holding the membrane once pairs bond, 1.2x the normal force
    at lam 0.04) to 1e-4 of the normal force (measured: 1.7e-5 and 1.7e-6, anchors to
    1e-12 t; three vertices bond after lam 0.03) (~15 s CPU after compilation).
    Why it holds: a pair bonds at an accepted state (:meth:`gelshell.contact.Contact.bond`),
    so at the same load levels the anchors do not depend on the scheme's iterates. With
    the anchors set in the Uzawa update in which a pair first pressed (the rule before
    session 13) the monolithic scheme cut the increment to 0.03 into four and, at lam
    0.04, its normal force was 1.2e-2 and its tangential force 0.17 of the normal force
    away from the staggered one's, its anchors 2e-5 apart (measured)."""
    out = {}
    for scheme in ("staggered", "monolithic"):
        res, mesh, cfg, model = _capsule_run("capsule-shear", [
            "geometry.params.size=0.14", "solver.lam_end=0.04", "solver.steps=4",
            "solver.dlam_max=0.01", f"solver.scheme={scheme}", "solver.tol_r=1e-6"])
        assert res.completed
        t = cfg.parts[0].thickness
        for st in res.states:
            assert model.contact.gaps(st.u, st.lam).min() > -1e-6 * t
        out[scheme] = [(r.lam, r.obstacles["plate"], st.contact.stuck, st.contact.anchor)
                       for r, st in zip(res.history, res.states)]
    a, b = out["staggered"], out["monolithic"]
    np.testing.assert_allclose([x[0] for x in a], [0.0, 0.01, 0.02, 0.03, 0.04],
                               rtol=0, atol=1e-12)
    assert [x[0] for x in b] == [x[0] for x in a]
    for (lam, (na, ta, *_), sa, aa), (_, (nb, tb, *_), sb, ab) in zip(a, b):
        np.testing.assert_array_equal(sa, sb)
        assert np.abs(aa[sa] - ab[sa]).max(initial=0.0) < 1e-6 * t, lam
        assert nb == pytest.approx(na, rel=1e-4, abs=1e-300), lam
        assert abs(tb - ta) <= 1e-4 * na, lam
    assert a[-1][2].sum() > a[-2][2].sum() == 1  # pairs bond after lam 0.03 (the pole before)
    assert a[-1][1][1] > 0.5 * a[-1][1][0]  # a real tangential force to compare


def _arrays_at(step: int):
    """(arrays, callback): the callback fills ``arrays`` with the state arrays of step
    ``step``, copied, as a run's checkpoint writer takes them (the run goes on)."""
    arrays: dict = {}

    def callback(rec, st):
        if rec.step == step:
            arrays.update({k: np.array(v) for k, v in st.to_arrays().items()})

    return arrays, callback


def _capsule_run(name: str, overrides: list[str], callback=None):
    """A built-in capsule configuration run as `gelshell run` runs it (without files):
    (result, mesh, config, model); ``callback(record, state)`` after each step, as the
    run's checkpoint writer is called."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path(name), overrides)
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, _options(cfg),
                       callback=callback)
    return res, mesh, cfg, model


def _rim_distance(mesh, x) -> float:
    rim = mesh.points[mesh.vertex_sets["holes"]]
    return float(np.linalg.norm(rim - np.asarray(x, float), axis=1).min())


#: capsule-compression with the session-8 thickness t/R = 0.03 (plate at R + t/2, travel
#: 0.13 R): the case that cracks under the plate (docs/seed_devices.md)
THICK = ["parts[0].thickness=0.03", "obstacle[0].point=[0, 0, 1.015]",
         "obstacle[0].path=[[0, 0, -0.13]]", "solver.steps=30"]


#: capsule-shear with the session-9 squeeze of 0.05 R (up to lam = 0.2) before the 0.2 R
#: slide: the case that cracks at the edge of the bonded region (docs/seed_devices.md)
SHALLOW = ["obstacle[0].path=[[0, 0, -0.05], [0.2, 0, -0.05]]", "obstacle[0].at=[0.2, 1.0]"]


@pytest.mark.slow
def test_capsule_compression_coarse_run_cracks_at_a_hole():
    """The whole coarse capsule-compression run (plates, t/R = 0.02, h = 0.05 R; ~1.5 min
    CPU with the config's penalty 10, 6 min wall on a loaded machine): the force rises
    while the contact region grows (> 20 vertices), the flattened cap inverts before the
    crack (the contact region becomes a ring: fewer than half its largest count; measured
    56 -> 14-17 vertices, as at the seed size, 51 -> 19), and the crack starts at a hole:
    within 1.5 l of a rim (measured: the seed size's vertex, 0.38 l from the rim of the
    hole nearest the pole, at u/R = 0.156), and the force drops by > 25 % once it runs
    (docs/seed_devices.md; at penalty 100 this mesh stayed flattened and cracked on that
    rim at u/R = 0.122)."""
    res, mesh, cfg, _ = _capsule_run("capsule-compression", ["geometry.params.size=0.05"])
    l = cfg.parts[0].l
    assert res.initiation is not None
    assert _rim_distance(mesh, res.initiation.point) < 1.5 * l
    k = res.initiation.step
    n_in = [r.obstacles["plate"][4] for r in res.history[:k]]
    assert max(n_in) > 20  # a contact region, not a point
    assert n_in[-1] < 0.5 * max(n_in)  # inverted: a ring under the plate
    f = res.column("force")
    assert f[k:].min() < 0.75 * f.max()


@pytest.mark.slow
def test_capsule_compression_thicker_cracks_in_the_contact_region():
    """The coarse run with t/R = 0.03 (h = 0.05 R, ~3 min CPU): the crack starts in the
    flattened contact region at the pole, not at a hole (measured in session 9: the force
    peaks at 1.13e-4 at u/R = 0.072 with 25 vertices in contact, the centre then lifts off
    as the pole softens, 11 vertices in contact, and the pole cracks at u/R = 0.089 with
    the force still 9.2e-5): flattening the cap bends it by the strain t / (2 R) = 1.5 %,
    close to the critical strain, which is why the default is t/R = 0.02
    (docs/seed_devices.md)."""
    res, mesh, cfg, _ = _capsule_run("capsule-compression",
                                     ["geometry.params.size=0.05"] + THICK)
    assert res.initiation is not None
    k = res.initiation.step
    f = res.column("force")
    peak = int(np.argmax(f[:k + 1]))
    assert peak < k
    x = np.asarray(res.initiation.point)
    assert np.arccos(x[2] / np.linalg.norm(x)) < 0.2
    n_in = [r.obstacles["plate"][4] for r in res.history]
    assert n_in[peak] > 20 and n_in[k - 1] < n_in[peak]  # the centre lifted off


def _polar_deg(x) -> np.ndarray:
    x = np.atleast_2d(np.asarray(x, float))
    return np.degrees(np.arccos(x[:, 2] / np.linalg.norm(x, axis=1)))


def test_capsule_compression_damage_moves_from_the_pole_to_the_nearest_hole():
    """The default suite's counterpart of the slow coarse run's crack at a hole: on a
    coarser eighth (h = 0.1 R, 561 triangles) squeezed to u/R = 0.075 (a quarter of the
    travel; the stepping takes 7 steps of 0.0075-0.01125 R), the least intact vertex is
    the pole while the edge of the plate's contact region is far from the holes (u/R <=
    0.06, edge polar angle < 20 deg; measured: the pole up to u/R = 0.064, min p 0.90)
    and then moves to the rim of the hole nearest the pole (within l of it at u/R =
    0.075, measured on it, min p 0.85; its rim from polar angle 27.5 deg), as on the
    h = 0.05 R mesh at u/R = 0.0625 (docs/seed_devices.md; with steps of 0.0075 R: the
    pole up to 0.06, 0.8 l from the rim at 0.0675, on it at 0.075, and the same on
    h = 0.08 R, 844 triangles) (~5-10 s)."""
    res, mesh, cfg, model = _capsule_run("capsule-compression", [
        "geometry.params.size=0.1", "solver.lam_end=0.25", "solver.steps=5",
        "solver.dlam_max=0.05"])
    assert res.completed
    l = cfg.parts[0].l
    holes = [k for k in mesh.vertex_sets if k.startswith("hole_")]
    near = min(holes, key=lambda k: _polar_deg(mesh.points[mesh.vertex_sets[k]]).min())
    rim = mesh.points[mesh.vertex_sets[near]]
    assert _polar_deg(rim).min() > 25.0  # the first ring, not a hole at the pole
    u = 0.3 * res.column("lam")
    for r, st, ur in zip(res.history[1:], res.states[1:], u[1:]):
        x = np.asarray(r.min_p_point)
        touching = model.contact.v[st.contact.lam_n > 0]
        edge = _polar_deg(mesh.points[touching]).max()
        if ur <= 0.06 + 1e-9:
            assert _polar_deg(x)[0] < 1.0 and edge < 20.0, ur  # the pole, edge far
        elif ur >= 0.075 - 1e-9:
            assert np.linalg.norm(rim - x, axis=1).min() < l, ur  # the hole's rim
    assert u[-1] == pytest.approx(0.075) and res.history[-1].min_p < 0.9
    assert (u <= 0.06 + 1e-9).sum() >= 4  # the pole stage was sampled


def test_capsule_shear_bonded_plates_drag_the_capsule():
    """capsule-shear (bonded plates) on a coarse quarter (h = 0.14 R), squeezed by a
    shallow 0.05 R (SHALLOW: up to lam = 0.2, the bonding mechanics without the deep
    squeeze's damage) and slid a little (lam = 0.35: slide 0.0375 R): the bonded patch
    grows during the squeeze and never loses a vertex, every bonded vertex stays at its
    anchor (all three directions, 1e-6 t) and none penetrates, and the plate's force
    along the slide is positive and grows with it (~5 s CPU)."""
    res, mesh, cfg, model = _capsule_run("capsule-shear", SHALLOW + [
        "geometry.params.size=0.14", "solver.lam_end=0.35", "solver.steps=4",
        "solver.dlam_max=0.1"])
    assert res.completed
    t = cfg.parts[0].thickness
    c = model.contact
    stuck = []
    for st in res.states:
        assert c.gaps(st.u, st.lam).min() > -1e-6 * t
        b = st.contact.stuck
        x = mesh.points[c.v] + c.dofs.displacements(st.u)[c.v]
        slip = x[b] - c.obstacles[0].translation(st.lam) - st.contact.anchor[b]
        assert np.abs(slip).max(initial=0.0) < 1e-6 * t
        stuck.append(b.copy())
    for a, b in zip(stuck, stuck[1:]):
        assert np.all(b[a])  # bonded for good
    assert stuck[-1].sum() > stuck[1].sum() > 0
    lam = res.column("lam")
    f = res.column("force")
    slid = lam > 0.2 + 1e-9
    # (measured 3.5e-8, 1.8e-8, 5.9e-7 at the three slid levels: at the first two, a
    # slide of < 0.01 R, the force is at the level of the squeeze's residual shear)
    assert slid.sum() >= 2 and np.all(f[slid] > 0) and f[slid][-1] > 10 * f[slid][0]


@pytest.mark.slow
def test_capsule_shear_shallow_squeeze_cracks_at_the_bonded_patch_edge():
    """The whole coarse capsule-shear run with the session-9 squeeze of 0.05 R (SHALLOW;
    bonded plates, h = 0.06 R, ~1.5 min CPU): the
    force along the slide rises to a peak (measured 4.2e-5 at u/R = 0.135), drops by
    > 25 % as the damage localises, and the crack starts at the +x edge of the bonded
    contact region (measured: the bonded vertex of largest x, polar angle 15.2 deg), not
    at a hole (measured 4.9 l from the nearest rim), as with the glued cap: why the
    default squeezes deeper (docs/seed_devices.md)."""
    res, mesh, cfg, model = _capsule_run("capsule-shear",
                                         ["geometry.params.size=0.06"] + SHALLOW)
    l = cfg.parts[0].l
    assert res.initiation is not None
    x = np.asarray(res.initiation.point)
    assert x[0] > 0  # the leading side of the slide (+x)
    assert _rim_distance(mesh, x) > 3 * l
    k = res.initiation.step
    bonded = model.contact.v[res.states[k].contact.stuck]
    assert res.initiation.vertex in bonded
    assert x[0] > mesh.points[bonded, 0].max() - l  # at the patch's +x edge
    f = res.column("force")
    assert f[:k + 1].min() < f.max() and f[k] < 0.75 * f.max()


@pytest.mark.slow
def test_capsule_shear_coarse_run_cracks_at_a_hole():
    """The whole coarse capsule-shear run (bonded plates, squeezed by 0.11 R, then slid;
    h = 0.06 R, ~2.5 min CPU): after the squeeze the first-ring holes' rims are the least
    intact (measured min p 0.54 on both); during the slide the crack starts on the rim
    of the trailing first-ring hole (hole_12, x < 0; measured at u_slide/R = 0.048, on
    its rim at polar angle 33 deg) while the leading one's stays less damaged (measured
    0.46), and the run stops at the break, a running crack that lowers the force
    (docs/seed_devices.md)."""
    res, mesh, cfg, model = _capsule_run("capsule-shear", ["geometry.params.size=0.06"])
    l = cfg.parts[0].l
    assert res.initiation is not None and res.broken
    ini = res.initiation
    x = np.asarray(ini.point)
    assert ini.lam > 0.3  # in the slide, not the squeeze
    assert np.linalg.norm(_first_ring_rim(mesh, "hole_12") - x, axis=1).min() < l
    lam = res.column("lam")
    squeezed = int(np.flatnonzero(lam <= 0.3 + 1e-9)[-1])
    rims = [_first_ring_rim(mesh, h) for h in ("hole_0", "hole_12")]
    xs = np.asarray(res.history[squeezed].min_p_point)
    assert min(np.linalg.norm(r - xs, axis=1).min() for r in rims) < 0.5 * l
    p = res.states[ini.step].p
    assert p[mesh.vertex_sets["hole_0"]].min() > 0.3  # the leading hole still holds
    f = res.column("force")
    assert f[-1] < f[:ini.step].max()  # the running crack lowered the force


@pytest.mark.slow
def test_capsule_between_rough_plates_rolls_when_sheared():
    """capsule-shear with rough plates instead of bonded ones (t/R = 0.03 and the session-8
    path: squeezed by 0.05 R, then slid by 0.1 R; h = 0.06 R, ~3 min): the capsule rolls
    between the plates: the force along the slide stays below 5 % of the normal force
    (measured 1.8e-6 against 1.5e-4; the glued cap's shear force peaks at 2.1e-4), the
    patch stays stuck (no pair slips: the run converged with rough contact), and no crack
    starts: why the default is bonded (docs/seed_devices.md)."""
    res, mesh, cfg, _ = _capsule_run("capsule-shear", [
        "geometry.params.size=0.06", "obstacle[0].friction=rough",
        "parts[0].thickness=0.03", "obstacle[0].point=[0, 0, 1.015]",
        "obstacle[0].path=[[0, 0, -0.05], [0.1, 0, -0.05]]", "obstacle[0].at=[0.3, 1.0]",
        "solver.steps=30"])
    assert res.completed and res.initiation is None
    normal = np.array([r.obstacles["plate"][0] for r in res.history])
    along = np.abs(res.column("force"))
    assert along.max() < 0.05 * normal.max()
    assert res.state.contact.stuck.sum() > 10


@pytest.mark.parametrize("shape,inside,friction", [("plane", False, "frictionless"),
                                                   ("sphere", False, "rough"),
                                                   ("cylinder", False, "frictionless"),
                                                   ("cylinder", True, "rough"),
                                                   ("plane", False, "bonded"),
                                                   ("sphere", False, "bonded")])
def test_contact_energy_gradient_and_hessian_are_consistent(shape, inside, friction):
    """The contact term's gradient and (generalised) Hessian against central differences
    of the energy / gradient at a state with pairs in contact, open and (rough, bonded)
    stuck: Newton's tangent is consistent. For curved obstacles the rough stuck pairs'
    projector is held fixed in the derivatives (module docstring), so rough curved cases
    compare the normal part only (stuck slip zero); a bonded pair's anchor holds all
    three directions (P = I, exact), so bonded pairs are stuck on every shape."""
    rough, bonded = friction == "rough", friction == "bonded"
    mesh = rectangle(3, 3, 1.0, 1.0)
    rng = np.random.default_rng(1)
    if shape == "plane":
        ob = Obstacle("o", "plane", point=(0.5, 0.5, 0.01), normal=(0.2, 0.1, -1.0),
                      rough=rough, bonded=bonded, path=((0.0, 0.0, -0.01),))
    elif shape == "sphere":
        ob = Obstacle("o", "sphere", point=(1 / 3, 1 / 3, 0.52), radius=0.5, rough=rough,
                      bonded=bonded, path=((0.0, 0.0, -0.03),))
    else:
        ob = Obstacle("o", "cylinder", point=(0.5, 0.5, -0.45 if inside else 0.5),
                      axis=(1.0, 0.2, 0.0), radius=0.5, inside=inside, rough=rough,
                      path=((0.0, 0.0, -0.03),))
    h = np.full(mesh.n_vertices, 0.01)
    c = Contact(mesh, [ob], h, np.full(mesh.n_vertices, 1.0), penalty=3.0)
    n = c.dofs.n_dof
    u = np.zeros(n)
    u[:3 * mesh.n_vertices] = 0.01 * rng.standard_normal(3 * mesh.n_vertices)
    cs = c.initial_state()
    cs.stuck[:] = False  # (rough pairs touching in the reference start stuck)
    cs.lam_n[:] = np.abs(rng.standard_normal(c.n_pairs)) * 0.02 * (rng.random(c.n_pairs) > 0.3)
    if (rough and shape == "plane") or bonded:
        cs.stuck[::2] = True
        cs.anchor[:] = mesh.points[c.v] + 0.003 * rng.standard_normal((c.n_pairs, 3))
        cs.mu_t[:] = 0.01 * rng.standard_normal((c.n_pairs, 3))
    lam = 0.7
    E, g, K = c.energy_gradient_hessian(u, lam, cs)
    q = (cs.lam_n - c.rho * c.gaps(u, lam))[~(bonded & cs.stuck)]
    assert (q > 1e-4).any() and (q < -1e-4).any()  # in contact and open pairs
    eps = 1e-7
    dofs = np.arange(3 * mesh.n_vertices)
    gfd = np.array([(c.energy(u + eps * np.eye(n)[i], lam, cs)
                     - c.energy(u - eps * np.eye(n)[i], lam, cs)) / (2 * eps) for i in dofs])
    np.testing.assert_allclose(g[dofs], gfd, rtol=1e-5, atol=1e-7 * np.abs(g).max())
    Kfd = np.column_stack([(c.energy_gradient(u + eps * np.eye(n)[i], lam, cs)[1]
                            - c.energy_gradient(u - eps * np.eye(n)[i], lam, cs)[1])
                           / (2 * eps) for i in dofs])
    np.testing.assert_allclose(K.toarray()[np.ix_(dofs, dofs)], Kfd[dofs],
                               rtol=1e-4, atol=1e-6 * np.abs(Kfd).max())


def test_obstacle_run_draws_its_contact_forces_and_an_obstacle_load_curve(tmp_path,
                                                                          monkeypatch):
    """A run with an obstacle (capsule-compression, coarse, two steps) writes
    contact_forces.png, a picture that is not blank, whose curves are the plate's normal
    and tangential forces of history.csv against its travel, and its load curve's axes
    name the obstacle's travel and contact force (labels and data, not pixels) (~5 s)."""
    import gelshell.plots as plots
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.pictures import draw_pictures
    from gelshell.results import read_history
    from gelshell.run import run_config
    from PIL import Image

    cfg = load_config(example_path("capsule-compression"),
                      ["geometry.params.size=0.14", "solver.lam_end=0.05",
                       "solver.steps=2", "solver.dlam_max=0.025"])
    out = tmp_path / "res"
    run_config(cfg, out, quiet=True, pictures=False)
    rows = read_history(out / "history.csv")
    calls = []
    real = plots.plot_curves
    monkeypatch.setattr(plots, "plot_curves", lambda *a, **k: calls.append((a, k))
                        or real(*a, **k))
    monkeypatch.setattr(plots, "plot_field", lambda *a, **k: a[3])
    monkeypatch.setattr(plots, "plot_fields", lambda *a, **k: a[2])
    written = draw_pictures(out, levels=[], renderer="matplotlib")
    assert out / "contact_forces.png" in written
    img = np.asarray(Image.open(out / "contact_forces.png").convert("L"), float)
    assert img.std() > 1.0  # not blank
    by_file = {a[1].name: (a, k) for a, k in calls}
    (curves, _), k = by_file["contact_forces.png"]
    assert [c[0] for c in curves] == ["plate: normal", "plate: tangential"]
    travel = [r["obstacle_plate_travel"] for r in rows]
    for (_, x, y), part in zip(curves, ("normal", "tangential")):
        np.testing.assert_array_equal(x, travel)
        np.testing.assert_array_equal(y, [r[f"obstacle_plate_{part}"] for r in rows])
    assert max(travel) == pytest.approx(0.3 * 0.05) and max(curves[0][2]) > 0
    assert "travel" in k["xlabel"] and "contact force" in k["ylabel"]
    (_, k), = [v for n, v in by_file.items() if n == "force_displacement.png"]
    assert "travel of plate" in k["xlabel"] and "contact force of plate" in k["ylabel"]
