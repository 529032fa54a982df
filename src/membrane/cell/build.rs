//! Building a `CellModel`: the reference data of a mesh, precomputed once in flat arrays.

use super::*;

/// Which triangle owns each edge, such that every triangle owns one or two: the depth-first
/// orientation of the dual graph (an edge belongs to the triangle that reaches it first), which
/// is strongly connected because the dual of a closed mesh has no bridge (Robbins 1939), so
/// every triangle has an outgoing and an incoming dual edge. Returns the owner per mesh edge.
pub(super) fn edge_owners(mesh: &Mesh) -> Vec<u32> {
    let nt = mesh.triangles.len();
    let mut tri_edges = vec![Vec::with_capacity(3); nt];
    for (i, e) in mesh.edges.iter().enumerate() {
        for &t in &e.tri {
            tri_edges[t as usize].push(i as u32);
        }
    }
    let mut owner = vec![u32::MAX; mesh.edges.len()];
    let mut seen = vec![false; nt];
    let mut stack: Vec<(u32, usize)> = Vec::new();
    for root in 0..nt {
        if seen[root] {
            continue;
        }
        seen[root] = true;
        stack.push((root as u32, 0));
        while let Some(top) = stack.last_mut() {
            let (t, k) = *top;
            let Some(&i) = tri_edges[t as usize].get(k) else {
                stack.pop();
                continue;
            };
            top.1 += 1;
            if owner[i as usize] != u32::MAX {
                continue;
            }
            owner[i as usize] = t;
            let e = &mesh.edges[i as usize];
            let u = if e.tri[0] == t { e.tri[1] } else { e.tri[0] };
            if !seen[u as usize] {
                seen[u as usize] = true;
                stack.push((u, 0));
            }
        }
    }
    owner
}

impl CellModel {
    /// Builds the model with `reference` (its current positions) as the stress-free shape.
    pub fn new(reference: &Mesh, params: MembraneParams) -> CellModel {
        let x = &reference.positions;
        let nt = reference.triangles.len();
        let edges: Vec<[u32; 4]> = reference
            .edges
            .iter()
            .map(|e| [e.v[0], e.v[1], e.opp[0], e.opp[1]])
            .collect();
        let theta_eq: Vec<f64> = edges
            .iter()
            .map(|e| {
                dihedral_angle(
                    x[e[0] as usize],
                    x[e[1] as usize],
                    x[e[2] as usize],
                    x[e[3] as usize],
                )
            })
            .collect();
        // Owned edges per triangle, as positions k of the edge t[k] → t[k+1].
        let owner = edge_owners(reference);
        let mut owned: Vec<Vec<usize>> = vec![Vec::new(); nt];
        for (i, e) in reference.edges.iter().enumerate() {
            let t = owner[i] as usize;
            let tv = reference.triangles[t];
            let k = (0..3)
                .find(|&k| {
                    let (p, q) = (tv[k], tv[(k + 1) % 3]);
                    (p, q) == (e.v[0], e.v[1]) || (p, q) == (e.v[1], e.v[0])
                })
                .expect("an edge lies on its triangles");
            owned[t].push(k);
        }
        assert!(
            owned.iter().all(|o| o.len() == 1 || o.len() == 2),
            "every triangle of a closed mesh owns one or two edges"
        );
        // Internal order: the triangles owning two edges first (stable), corners rotated so
        // that the owned edges are v0 → v1 and, for pairs, v2 → v0.
        let mut order: Vec<usize> = (0..nt).filter(|&t| owned[t].len() == 2).collect();
        let n_pair = order.len();
        order.extend((0..nt).filter(|&t| owned[t].len() == 1));
        let mut internal = vec![0u32; nt];
        for (j, &t) in order.iter().enumerate() {
            internal[t] = j as u32;
        }
        let tri: Vec<[u32; 3]> = order
            .iter()
            .map(|&t| {
                let o = &owned[t];
                let r = match o[..] {
                    [k] => k,
                    [k1, k2] if (k1 + 1) % 3 == k2 => k2,
                    [k1, _] => k1,
                    _ => unreachable!(),
                };
                let tv = reference.triangles[t];
                [tv[r], tv[(r + 1) % 3], tv[(r + 2) % 3]]
            })
            .collect();
        let mut tri_ref: [Vec<f64>; 4] = Default::default();
        for t in &tri {
            let r = triangle_reference(x[t[0] as usize], x[t[1] as usize], x[t[2] as usize]);
            for k in 0..4 {
                tri_ref[k].push(r[k]);
            }
        }
        // Edge slots: j → triangle j's v0 → v1, T + j → triangle j's v2 → v0.
        let index: std::collections::HashMap<(u32, u32), u32> = reference
            .edges
            .iter()
            .enumerate()
            .map(|(i, e)| ((e.v[0].min(e.v[1]), e.v[0].max(e.v[1])), i as u32))
            .collect();
        let edge_of = |a: u32, b: u32| index[&(a.min(b), a.max(b))] as usize;
        let ne = reference.edges.len();
        let mut slot_of = vec![u32::MAX; ne];
        let mut edge_v: [Vec<u32>; 4] = Default::default();
        let mut slot_cos = Vec::with_capacity(ne);
        let mut slot_sin = Vec::with_capacity(ne);
        let slots = (0..nt)
            .map(|j| (j, 0, 1))
            .chain((0..n_pair).map(|j| (j, 2, 0)));
        for (s, (j, ka, kb)) in slots.enumerate() {
            let (a, b) = (tri[j][ka], tri[j][kb]);
            let i = edge_of(a, b);
            let e = &reference.edges[i];
            let other = if owner[i] == e.tri[0] {
                e.tri[1]
            } else {
                e.tri[0]
            };
            debug_assert_eq!(internal[owner[i] as usize], j as u32);
            for (k, v) in [a, b, j as u32, internal[other as usize]]
                .into_iter()
                .enumerate()
            {
                edge_v[k].push(v);
            }
            slot_cos.push(theta_eq[i].cos());
            slot_sin.push(theta_eq[i].sin());
            slot_of[i] = s as u32;
        }
        assert_eq!(slot_cos.len(), ne, "E = 3T/2 on a closed mesh");
        let slot = |a: u32, b: u32| slot_of[edge_of(a, b)];
        let tri_edges = tri
            .iter()
            .map(|t| [slot(t[0], t[1]), slot(t[0], t[2]), slot(t[1], t[2])])
            .collect();
        let tri_v = [0, 1, 2].map(|k| tri.iter().map(|t| t[k]).collect());
        let mut m = CellModel {
            params,
            edge_v,
            tri_v,
            n_vertices: x.len(),
            triangles: reference.triangles.clone(),
            tri,
            tri_ref,
            tri_edges,
            edges,
            theta_eq,
            slot_cos,
            slot_sin,
            area0: 0.0,
            volume0: 0.0,
        };
        let (a, v) = m.area_volume(x);
        m.area0 = a;
        m.volume0 = v;
        m
    }

    /// The moduli.
    pub fn params(&self) -> &MembraneParams {
        &self.params
    }
    /// Number of vertices of one cell.
    pub fn n_vertices(&self) -> usize {
        self.n_vertices
    }
    /// The triangles (outward oriented).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
    /// Reference (rest) area A0.
    pub fn reference_area(&self) -> f64 {
        self.area0
    }
    /// Reference (rest) volume V0.
    pub fn reference_volume(&self) -> f64 {
        self.volume0
    }
    /// Rest dihedral angles θ^eq, one per edge in the mesh's edge order.
    pub fn rest_angles(&self) -> &[f64] {
        &self.theta_eq
    }
}
