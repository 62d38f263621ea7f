"""The Newton cost of contact (docs/contact.md, "Entering contact inside a Newton step"):
the feasible start of the mechanics Newton (gelshell.contact.Contact.feasible_start,
newton.contact_start) and what it saves on the plate-loaded capsule."""

from __future__ import annotations

import numpy as np
import gelshell.newton as N
from gelshell.bcs import Clamp, build_constraints
from gelshell.contact import Contact, ContactState, Obstacle
from gelshell.geometry.simple import rectangle
from gelshell.shell.model import Section, ShellModel
from gelshell.verify.obstacle import linear_material


def _sheet_contact(friction: str = "frictionless"):
    """A clamped 6 x 6 sheet (t = 0.05) under a plane whose contact face is at z = 0."""
    mesh = rectangle(6, 6, 1.0, 1.0)
    t = 0.05
    mirror, amap = build_constraints(mesh, [Clamp("left")])
    sec = Section(t, linear_material(1.0, 0.3))
    model = ShellModel(mesh, sec, mirror_edges=mirror)
    K0 = model.energy_gradient_hessian(np.zeros(model.n_dof))[2]
    plate = Obstacle("plate", "plane", point=(0.0, 0.0, t / 2), normal=(0.0, 0.0, -1.0),
                     rough=friction == "rough", bonded=friction == "bonded")
    return mesh, model, Contact.build(mesh, {0: sec}, [plate], K0)


def test_feasible_start_moves_only_the_new_penetrations_onto_the_contact_face():
    """Vertices pushed up through a frictionless plate: those with no force yet land on
    the contact face (gap 0) by a move along the normal alone; a pair that already
    carries a force (its penetration is the penalty's, force / rho) keeps its own; the
    other vertices and the edge angles do not move; without a new penetration u itself
    comes back; a rough plate's pairs are never moved (their anchors are set at the
    iterates), a bonded plate's are moved until they are bonded."""
    mesh, model, c = _sheet_contact()
    n = mesh.n_vertices
    rng = np.random.default_rng(3)
    u = 1e-3 * rng.standard_normal(model.n_dof)
    u[2:3 * n:3] = -1e-3 - np.abs(u[2:3 * n:3])  # every vertex below the face ...
    up = rng.choice(n, 9, replace=False)
    u[3 * up + 2] = 0.01 + 0.02 * rng.random(9)  # ... but 9, 0.01-0.03 above it
    cs = ContactState.zeros(c.n_pairs)
    pressed, new = up[:2], up[2:]
    cs.lam_n[pressed] = 1.0
    g0 = c.gaps(u, 0.0)
    assert np.all(g0[up] < 0)
    out = c.feasible_start(u, 0.0, cs)
    g1 = c.gaps(out, 0.0)
    np.testing.assert_allclose(g1[new], 0.0, atol=1e-15)
    np.testing.assert_array_equal(g1[pressed], g0[pressed])
    moved = np.zeros(model.n_dof, bool)
    moved[3 * new + 2] = True
    np.testing.assert_array_equal(out[~moved], u[~moved])  # only z of the new ones
    quiet = np.array(u)
    quiet[3 * up + 2] = -0.01  # all below the face
    assert c.feasible_start(quiet, 0.0, cs) is quiet
    c = _sheet_contact("rough")[2]
    assert c.feasible_start(u, 0.0, ContactState.zeros(c.n_pairs)) is u
    # a bonded plate: its pairs not bonded yet act frictionless within a load level (they
    # bond at accepted states, Contact.bond) and are moved as above; bonded pairs are not
    c = _sheet_contact("bonded")[2]
    cb = ContactState.zeros(c.n_pairs)
    cb.lam_n[pressed] = 1.0
    held, free = new[:3], new[3:]
    cb.stuck[held] = True
    g2 = c.gaps(c.feasible_start(u, 0.0, cb), 0.0)
    np.testing.assert_allclose(g2[free], 0.0, atol=1e-15)
    np.testing.assert_array_equal(g2[held], g0[held])
    np.testing.assert_array_equal(g2[pressed], g0[pressed])


def _capsule(start_feasible: bool):
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path("capsule-compression"), [
        "geometry.params.size=0.1", "solver.lam_end=0.15", "solver.steps=3",
        "solver.dlam_max=0.05"])
    model = build_model(cfg, build_mesh(cfg))
    orig = N.contact_start
    if not start_feasible:  # the code before session 12: start where the predictor is
        N.contact_start = lambda problem, amap, y, lam, E, r: (y, E, r)
    try:
        return run_fracture(model, cfg.solver.lam_end, cfg.solver.steps,
                            _options(cfg)), model.contact
    finally:
        N.contact_start = orig


def test_feasible_start_saves_tangents_on_the_capsule_to_the_same_forces():
    """The coarse capsule-compression (561 triangles, h = 0.1 R) in three steps of
    u/R = 0.015 (the steps held fixed, so both runs solve at the same loads): the secant
    predictor moves 5-7 vertices just outside the contact region up to 0.5 t through
    the plate; from the predictor the first mechanics solves took 18-26 Newton
    iterations and 12-21 tangents, from its feasible projection 8-14 and 3-9 (measured:
    65 Newton and 48 tangents against 35 and 20), to the same forces (to 6e-6; the
    staggered test's tolerance is 1e-4) and the same contact region (~3 s)."""
    (old, _), (new, c) = _capsule(False), _capsule(True)
    assert old.completed and new.completed
    assert len(old.history) == len(new.history) == 4
    f_old = np.array([r.force for r in old.history[1:]])
    f_new = np.array([r.force for r in new.history[1:]])
    np.testing.assert_allclose(f_new, f_old, rtol=1e-4)
    assert [int((s.contact.lam_n > 0).sum()) for s in new.states[1:]] == \
        [int((s.contact.lam_n > 0).sum()) for s in old.states[1:]]
    t_old = sum(r.tangents for r in old.history)
    t_new = sum(r.tangents for r in new.history)
    assert t_new <= 0.6 * t_old, (t_new, t_old)
    assert new.newton_iterations <= 0.75 * old.newton_iterations, \
        (new.newton_iterations, old.newton_iterations)
    for st in new.states[1:]:  # nothing penetrates beyond the Uzawa tolerance
        assert np.all(c.gaps(st.u, st.lam) >= -c.tol * 2.0 * c.h * (1 + 1e-9))
