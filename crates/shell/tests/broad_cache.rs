//! The cached broad phase (skin list) against a from-scratch reference.
//!
//! Every step, the candidates of [`ContactModel::broad_phase`] must be
//! exactly those of an O(n²) box test at the current positions: crossing
//! candidates (exact boxes overlap, no shared vertex, other panel unless
//! self contact) and proximity candidates (vertex–triangle of different
//! panels, boxes grown by range/2, from the vertex's lowest-id triangle),
//! whether the list was reused or rebuilt.

mod common;

use common::{equilateral_lattice, random_v3, rng, Rng64};
use shell::contact::ContactModel;
use shell::{ShellMesh, Topology, V3};

type Pairs = Vec<(usize, usize)>;

/// O(n²) reference: (crossing candidates, proximity candidates), sorted.
fn reference(
    x: &[V3],
    tris: &[[usize; 3]],
    panel: &[usize],
    self_contact: bool,
    range: f64,
) -> (Pairs, Pairs) {
    let bounds: Vec<([f64; 3], [f64; 3])> = tris
        .iter()
        .map(|t| {
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for &v in t {
                for d in 0..3 {
                    lo[d] = lo[d].min(x[v][d]);
                    hi[d] = hi[d].max(x[v][d]);
                }
            }
            (lo, hi)
        })
        .collect();
    let mut owner = vec![usize::MAX; x.len()];
    for (k, t) in tris.iter().enumerate() {
        for &v in t {
            owner[v] = owner[v].min(k);
        }
    }
    let h = 0.5 * range;
    let touch = |i: usize, j: usize, g: f64| {
        let ((li, hi), (lj, hj)) = (bounds[i], bounds[j]);
        (0..3).all(|d| li[d] - g <= hj[d] + g && lj[d] - g <= hi[d] + g)
    };
    let (mut crossing, mut proximity) = (Vec::new(), Vec::new());
    for i in 0..tris.len() {
        for j in i + 1..tris.len() {
            let shares = tris[i].iter().any(|v| tris[j].contains(v));
            let between = panel[i] != panel[j];
            if !shares && (self_contact || between) && touch(i, j, 0.0) {
                crossing.push((i, j));
            }
            if range > 0.0 && between && touch(i, j, h) {
                for (a, b) in [(i, j), (j, i)] {
                    for &v in &tris[a] {
                        if owner[v] == a {
                            proximity.push((v, b));
                        }
                    }
                }
            }
        }
    }
    proximity.sort_unstable();
    (crossing, proximity)
}

/// Three panels: flat lattices A (z = 0) and B (rotated, `gap` above), and
/// C, a strip rolled into a loose spiral (self contact between its laps)
/// that reaches over A. Returns the mesh and the panels' vertex ranges.
fn scene(gap: f64) -> (ShellMesh, [std::ops::Range<usize>; 3]) {
    let mut mesh = ShellMesh::new();
    let (a, ta) = equilateral_lattice(12, 8, 0.1, 0.0);
    let (b, tb) = equilateral_lattice(12, 8, 0.1, 0.9);
    let b: Vec<V3> = b.iter().map(|p| p + V3::new(0.6, -0.2, gap)).collect();
    let (c, tc) = equilateral_lattice(40, 4, 0.05, 0.0);
    let r0 = 0.12;
    let pitch = 0.03 / std::f64::consts::TAU;
    let c: Vec<V3> = c
        .iter()
        .map(|p| {
            let th = p.x / r0;
            let r = r0 + pitch * th;
            V3::new(0.3 + r * th.sin(), 0.2 + p.y, r0 + 0.01 - r * th.cos())
        })
        .collect();
    let mut ranges = Vec::new();
    for (x, t) in [(&a, &ta), (&b, &tb), (&c, &tc)] {
        let p = mesh.add_mesh(x, None, t).unwrap();
        let info = &mesh.panels()[p];
        ranges.push(info.vertex_offset..info.vertex_offset + info.vertex_count);
    }
    (mesh, ranges.try_into().unwrap())
}

fn model(mesh: &ShellMesh, x: &[V3], self_contact: bool, range: f64) -> ContactModel {
    let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
    ContactModel::new(
        x,
        mesh.triangles(),
        mesh.triangle_panels(),
        &topo,
        self_contact,
    )
    .with_proximity(x, range)
}

/// What one broad phase did.
struct Outcome {
    rebuilt: bool,
    crossing: Pairs,
    proximity: Pairs,
}

/// Runs the broad phase at `x` and checks it against the reference.
fn check(
    cm: &mut ContactModel,
    mesh: &ShellMesh,
    x: &[V3],
    self_contact: bool,
    range: f64,
    what: &str,
) -> Outcome {
    let before = cm.rebuilds();
    let n = cm.broad_phase(x).unwrap();
    let (crossing, proximity) = reference(
        x,
        mesh.triangles(),
        mesh.triangle_panels(),
        self_contact,
        range,
    );
    assert_eq!(n, crossing.len(), "{what}: candidate count");
    assert_eq!(
        cm.candidate_pairs(),
        &crossing[..],
        "{what}: crossing candidates"
    );
    let mut got = cm.proximity_pairs().to_vec();
    got.sort_unstable();
    assert_eq!(got, proximity, "{what}: proximity candidates");
    Outcome {
        rebuilt: cm.rebuilds() > before,
        crossing,
        proximity,
    }
}

/// Moves every vertex of `range` by up to `s` (> 0) in each coordinate, plus `drift`.
fn jiggle(x: &mut [V3], r: &mut Rng64, range: std::ops::Range<usize>, s: f64, drift: V3) {
    for p in &mut x[range] {
        *p += random_v3(r, s) + drift;
    }
}

/// Translates the vertices of `range` by `d`.
fn shift(x: &mut [V3], range: std::ops::Range<usize>, d: V3) {
    x[range].iter_mut().for_each(|p| *p += d);
}

/// A motion sequence: each entry (label, new positions), built step by step.
fn motions(
    mesh: &ShellMesh,
    panels: &[std::ops::Range<usize>; 3],
    skin: f64,
) -> Vec<(String, Vec<V3>)> {
    let [a, b, c] = panels.clone();
    let all = 0..mesh.vertex_count();
    let mut r = rng(3);
    let mut x = mesh.positions().to_vec();
    let mut out = vec![("start".to_string(), x.clone())];
    // Small random moves: reused, until they add up past the skin.
    for k in 0..12 {
        jiggle(&mut x, &mut r, all.clone(), 0.3 * skin, V3::zeros());
        out.push((format!("jiggle {k}"), x.clone()));
    }
    // A and B approach each other by 0.8 skin per step until B passes
    // through A: every vertex moves < skin per step, so only the
    // displacement accumulated since the rebuild catches it.
    for k in 0..16 {
        let d = V3::new(0.0, 0.0, 0.4 * skin);
        jiggle(&mut x, &mut r, a.clone(), 0.05 * skin, d);
        jiggle(&mut x, &mut r, b.clone(), 0.05 * skin, -d);
        out.push((format!("approach {k}"), x.clone()));
    }
    // A jump (a teleport of B).
    shift(&mut x, b.clone(), V3::new(0.35, 0.1, 0.0));
    out.push(("jump".to_string(), x.clone()));
    out.push(("unmoved".to_string(), x.clone()));
    // The spiral's laps move against each other, just under the skin per step.
    for k in 0..8 {
        jiggle(&mut x, &mut r, c.clone(), 0.45 * skin, V3::zeros());
        out.push((format!("spiral {k}"), x.clone()));
    }
    out
}

#[test]
fn cached_candidates_equal_a_fresh_reference_over_random_motion() {
    let (mesh, panels) = scene(0.1);
    let range = 0.03;
    for self_contact in [true, false] {
        let mut cm = model(&mesh, mesh.positions(), self_contact, range);
        let skin = cm.skin_margin();
        assert!(skin > 0.005 && skin < 0.05, "skin {skin}");
        let (mut reused, mut rebuilt, mut changed_on_reuse) = (0, 0, 0);
        let (mut within, mut between, mut near) = (0, 0, 0);
        let mut last: Option<Outcome> = None;
        let panel = mesh.triangle_panels();
        for (what, x) in motions(&mesh, &panels, skin) {
            let o = check(&mut cm, &mesh, &x, self_contact, range, &what);
            if what == "jump" {
                assert!(o.rebuilt, "a jump must rebuild");
            }
            if what == "unmoved" {
                assert!(!o.rebuilt, "no motion must reuse");
            }
            if o.rebuilt {
                rebuilt += 1;
            } else {
                reused += 1;
                if last
                    .as_ref()
                    .is_some_and(|l| l.crossing != o.crossing || l.proximity != o.proximity)
                {
                    changed_on_reuse += 1;
                }
            }
            within += o
                .crossing
                .iter()
                .filter(|&&(i, j)| panel[i] == panel[j])
                .count();
            between += o
                .crossing
                .iter()
                .filter(|&&(i, j)| panel[i] != panel[j])
                .count();
            near += o.proximity.len();
            last = Some(o);
        }
        eprintln!(
            "self_contact {self_contact}: {rebuilt} rebuilds, {reused} reuses \
             ({changed_on_reuse} with new candidates); candidates within {within}, \
             between {between}, proximity {near}"
        );
        // The sequence exercises both paths, and the reused list is filtered.
        assert!(
            rebuilt >= 5 && reused >= 15,
            "{rebuilt} rebuilds, {reused} reuses"
        );
        assert!(
            changed_on_reuse >= 5,
            "only {changed_on_reuse} reuses changed"
        );
        assert!(between > 0 && near > 0);
        assert_eq!(within > 0, self_contact);
    }
}

#[test]
fn candidates_and_their_order_do_not_depend_on_the_skin() {
    let (mesh, panels) = scene(0.1);
    let range = 0.03;
    let base = model(&mesh, mesh.positions(), true, range);
    let skin = base.skin_margin();
    let mut models: Vec<ContactModel> = [0.0, skin, 4.0 * skin, f64::NAN, -1.0]
        .iter()
        .map(|&m| model(&mesh, mesh.positions(), true, range).with_skin_margin(m))
        .collect();
    assert_eq!(models[3].skin_margin(), 0.0, "NaN skin counts as 0");
    assert_eq!(models[4].skin_margin(), 0.0, "negative skin counts as 0");
    let steps = motions(&mesh, &panels, skin);
    for (what, x) in &steps {
        let got: Vec<(Pairs, Pairs)> = models
            .iter_mut()
            .map(|cm| {
                cm.broad_phase(x).unwrap();
                (cm.candidate_pairs().to_vec(), cm.proximity_pairs().to_vec())
            })
            .collect();
        for g in &got[1..] {
            assert!(g == &got[0], "{what}: candidates differ between skins");
        }
    }
    // Skin 0 rebuilds whenever anything moved; a larger skin less often.
    assert_eq!(models[0].rebuilds(), steps.len() - 1);
    assert!(models[2].rebuilds() < models[1].rebuilds());
    assert!(models[1].rebuilds() < models[0].rebuilds());
}

#[test]
fn non_finite_positions_rebuild_without_panicking() {
    let (mesh, _) = scene(0.1);
    let range = 0.03;
    let x = mesh.positions().to_vec();
    let mut bad = x.clone();
    bad[5] = V3::new(f64::NAN, 0.0, 0.0);
    bad[300] = V3::new(0.0, f64::INFINITY, 0.0);
    bad[301] = V3::new(0.0, f64::NEG_INFINITY, 0.0);
    // Built at non-finite positions, then used at finite ones.
    let mut cm = model(&mesh, &bad, true, range);
    cm.broad_phase(&bad).unwrap();
    check(
        &mut cm,
        &mesh,
        &x,
        true,
        range,
        "finite after a non-finite start",
    );
    // Non-finite positions between finite ones: every call rebuilds.
    let before = cm.rebuilds();
    for _ in 0..2 {
        cm.broad_phase(&bad).unwrap();
    }
    assert_eq!(
        cm.rebuilds(),
        before + 2,
        "non-finite positions must rebuild"
    );
    let o = check(&mut cm, &mesh, &x, true, range, "finite again");
    assert!(o.rebuilt);
    assert!(!check(&mut cm, &mesh, &x, true, range, "unmoved").rebuilt);
}

/// The stored list is bounded: positions that blow up (every box overlapping
/// every other) give `TooManyCandidates` with a message saying what to
/// change, not an unbounded allocation; the model recovers at sane positions.
#[test]
fn a_blown_up_state_fails_clearly_instead_of_growing_the_list() {
    let (mesh, _) = scene(0.1);
    let range = 0.03;
    let x = mesh.positions().to_vec();
    let mut cm = model(&mesh, &x, true, range);
    let sane = cm.broad_phase(&x).unwrap();
    // Every vertex of every panel scattered over one small ball: all boxes
    // overlap, ~n²/2 pairs.
    let mut r = rng(77);
    let blown: Vec<V3> = x.iter().map(|_| random_v3(&mut r, 0.05)).collect();
    let n = mesh.triangle_count();
    cm.set_pair_limit(20 * n);
    let err = cm.broad_phase(&blown).unwrap_err();
    assert!(
        matches!(err, shell::ShellError::TooManyCandidates { limit, .. } if limit == 20 * n),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("candidate triangle pairs") && msg.contains("dt"),
        "{msg}"
    );
    assert!(cm.candidate_pairs().is_empty());
    // Back at the sane positions: the same list as before.
    assert_eq!(cm.broad_phase(&x).unwrap(), sane);
}
