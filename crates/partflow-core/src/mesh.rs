//! Triangle-mesh walls: contact with faces, edges and vertices, one contact per particle per
//! flat face whatever the triangulation.
//!
//! Coplanar neighbouring triangles are merged into *groups* (a flat face); edges inside a
//! group and vertices whose triangles are all of one group belong to the group. The features
//! a sphere can touch are the groups, the remaining (real) edges and the remaining vertices,
//! numbered in that order.
//!
//! For each triangle within reach the nearest point to the centre is found with its Voronoi
//! region (interior, edge, vertex: Ericson, *Real-Time Collision Detection*, §5.1.5) and
//! mapped to its feature. A feature is a contact only where it is the nearest point of every
//! triangle around it: an edge is dropped if a triangle containing it has its nearest point
//! elsewhere, a vertex likewise. So a sphere on a flat face touches one group (its normal the
//! plane's, whatever the triangulation); on a convex edge or vertex it touches that edge or
//! vertex once (its normal from the centre to the point); in a concave corner each face; and
//! nothing leaks through a shared edge, since every nearest point is some feature's.
//!
//! Both sides of every triangle act. A closed mesh (every edge shared by two triangles) also
//! tells inside from outside (by ray parity) for placing particles.
use crate::geometry::{touch_point, Bins, Motion, Touch};
use crate::{add, cross, dot, norm, scale, sub, Vec3};

/// A triangle mesh and what contact needs of it (groups, features, a grid of triangles).
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Vertices [length].
    pub vertices: Vec<Vec3>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    normal: Vec<Vec3>,
    /// normal · (a vertex) of each triangle: |normal · r − offset| bounds r's distance to it
    /// from below (one product rules out most triangles in reach of the rows but not of a step).
    offset: Vec<f64>,
    group: Vec<u32>,
    groups: u32,
    group_normal: Vec<Vec3>,
    group_point: Vec<Vec3>,
    /// Feature of edge `k` of triangle t (vertices k, k+1).
    edge_feature: Vec<[u32; 3]>,
    vertex_feature: Vec<u32>,
    features: u32,
    closed: bool,
    grid: Grid,
}

/// The mesh's triangles binned by cell ([`Bins`]), and its size.
#[derive(Debug, Clone, Default, PartialEq)]
struct Grid {
    bins: Bins,
    /// Largest extent of the mesh [length].
    size: f64,
}

/// Where on a triangle its nearest point lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Region {
    Inside,
    /// Edge k (vertices k, k + 1 mod 3).
    Edge(u8),
    Vertex(u8),
}

/// Cosine above which two triangle normals count as parallel (coplanar neighbours merge).
const COPLANAR: f64 = 1.0 - 1e-10;

impl Mesh {
    /// A mesh of `triangles` over `vertices`. Degenerate triangles (zero area, or repeated
    /// vertices) must already be removed; the caller reports them.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Mesh {
        let nt = triangles.len();
        let normal: Vec<Vec3> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| vertices[k as usize]);
                let n = cross(sub(b, a), sub(c, a));
                scale(n, 1.0 / norm(n))
            })
            .collect();
        // edges: (low vertex, high vertex) → triangles
        let mut edges: Vec<((u32, u32), u32, u8)> = Vec::with_capacity(3 * nt);
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                edges.push(((a.min(b), a.max(b)), t as u32, k as u8));
            }
        }
        edges.sort_unstable();
        // groups by union–find over coplanar neighbours
        let mut parent: Vec<u32> = (0..nt as u32).collect();
        fn root(p: &mut [u32], mut x: u32) -> u32 {
            while p[x as usize] != x {
                p[x as usize] = p[p[x as usize] as usize];
                x = p[x as usize];
            }
            x
        }
        let size = {
            let (lo, hi) = bounds_of(&vertices);
            norm(sub(hi, lo)).max(f64::MIN_POSITIVE)
        };
        let mut k = 0;
        let mut closed = true;
        while k < edges.len() {
            let mut e = k + 1;
            while e < edges.len() && edges[e].0 == edges[k].0 {
                e += 1;
            }
            closed &= e - k == 2;
            for x in k..e {
                for y in x + 1..e {
                    let (t1, t2) = (edges[x].1 as usize, edges[y].1 as usize);
                    let c = dot(normal[t1], normal[t2]).abs();
                    // coplanar: parallel normals and the far vertex of t2 on t1's plane
                    let far = triangles[t2]
                        .iter()
                        .map(|&v| dot(sub(vertices[v as usize], vertices[triangles[t1][0] as usize]), normal[t1]).abs());
                    if c >= COPLANAR && far.fold(0.0, f64::max) <= 1e-9 * size {
                        let (a, b) = (root(&mut parent, t1 as u32), root(&mut parent, t2 as u32));
                        parent[a.max(b) as usize] = a.min(b);
                    }
                }
            }
            k = e;
        }
        let mut group = vec![0u32; nt];
        let mut id = vec![u32::MAX; nt];
        let mut groups = 0;
        for t in 0..nt {
            let r = root(&mut parent, t as u32) as usize;
            if id[r] == u32::MAX {
                id[r] = groups;
                groups += 1;
            }
            group[t] = id[r];
        }
        // one plane per group: the normal of its first triangle (sign), averaged
        let mut group_normal = vec![[0.0; 3]; groups as usize];
        let mut group_point = vec![[0.0; 3]; groups as usize];
        let mut seen = vec![false; groups as usize];
        for t in 0..nt {
            let g = group[t] as usize;
            if !seen[g] {
                seen[g] = true;
                group_normal[g] = normal[t];
                group_point[g] = vertices[triangles[t][0] as usize];
            }
        }
        // features: groups, then real edges, then real vertices
        let mut edge_feature = vec![[0u32; 3]; nt];
        let mut features = groups;
        let mut k = 0;
        let mut vertex_groups: Vec<Option<u32>> = vec![None; vertices.len()];
        let mut vertex_real = vec![false; vertices.len()];
        for (t, tri) in triangles.iter().enumerate() {
            for &v in tri {
                match vertex_groups[v as usize] {
                    None => vertex_groups[v as usize] = Some(group[t]),
                    Some(g) if g != group[t] => vertex_real[v as usize] = true,
                    _ => {}
                }
            }
        }
        while k < edges.len() {
            let mut e = k + 1;
            while e < edges.len() && edges[e].0 == edges[k].0 {
                e += 1;
            }
            let g0 = group[edges[k].1 as usize];
            let internal = e - k == 2 && group[edges[k + 1].1 as usize] == g0;
            let f = if internal {
                g0
            } else {
                features += 1;
                features - 1
            };
            if !internal || e - k != 2 {
                // a boundary or non-manifold edge: its vertices are real
                let (a, b) = edges[k].0;
                vertex_real[a as usize] |= e - k != 2;
                vertex_real[b as usize] |= e - k != 2;
            }
            for x in &edges[k..e] {
                edge_feature[x.1 as usize][x.2 as usize] = f;
            }
            k = e;
        }
        let vertex_feature: Vec<u32> = (0..vertices.len())
            .map(|v| {
                if vertex_real[v] {
                    features += 1;
                    features - 1
                } else {
                    vertex_groups[v].unwrap_or(0)
                }
            })
            .collect();
        let grid = Grid::build(&vertices, &triangles);
        let offset = triangles.iter().zip(&normal).map(|(t, &n)| dot(n, vertices[t[0] as usize])).collect();
        Mesh {
            vertices,
            triangles,
            normal,
            offset,
            group,
            groups,
            group_normal,
            group_point,
            edge_feature,
            vertex_feature,
            features,
            closed,
            grid,
        }
    }

    /// Number of features (groups, real edges, real vertices).
    pub fn features(&self) -> u32 {
        self.features
    }

    /// Number of flat faces (coplanar groups).
    pub fn groups(&self) -> u32 {
        self.groups
    }

    /// Whether every edge is shared by exactly two triangles.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// Lower and upper corners of the vertices [length].
    pub fn bounds(&self) -> (Vec3, Vec3) {
        bounds_of(&self.vertices)
    }

    /// The mesh at time `t` under `motion`.
    /// A rigid motion keeps the topology (groups, features): only the vertices, normals and
    /// planes move, and the grid is rebuilt (O(triangles), every step of a moving mesh).
    pub fn moved(&self, motion: &Motion, t: f64) -> Mesh {
        let vertices: Vec<Vec3> = self.vertices.iter().map(|&v| motion.place(v, t)).collect();
        let normal: Vec<Vec3> = self.normal.iter().map(|&n| motion.turn(n, t)).collect();
        let offset = self.triangles.iter().zip(&normal).map(|(tr, &n)| dot(n, vertices[tr[0] as usize])).collect();
        Mesh {
            grid: Grid::build(&vertices, &self.triangles),
            group_normal: self.group_normal.iter().map(|&n| motion.turn(n, t)).collect(),
            group_point: self.group_point.iter().map(|&p| motion.place(p, t)).collect(),
            vertices,
            normal,
            offset,
            ..self.clone()
        }
    }

    /// Appends `(wall, triangle)` for every triangle within `reach` of `r` (ascending).
    pub fn near(&self, r: Vec3, reach: f64, wall: u32, out: &mut Vec<(u32, u32)>) {
        let before = out.len();
        self.grid.bins.visit(r, reach, |t| {
            if self.plane_distance(t as usize, r) >= reach {
                return;
            }
            let (q, _) = self.nearest(t as usize, r);
            let d = sub(q, r);
            if dot(d, d) < reach * reach {
                out.push((wall, t));
            }
        });
        out[before..].sort_unstable();
        let mut w = before;
        for k in before..out.len() {
            if k == before || out[k] != out[w - 1] {
                out[w] = out[k];
                w += 1;
            }
        }
        out.truncate(w);
    }

    /// Whether any triangle lies within `reach` of `r`.
    pub fn any_within(&self, r: Vec3, reach: f64) -> bool {
        let mut hit = false;
        self.grid.bins.visit(r, reach, |t| {
            if !hit {
                let (q, _) = self.nearest(t as usize, r);
                hit = norm(sub(q, r)) < reach;
            }
        });
        hit
    }

    /// The contacts of a sphere (`r`, `rad`) with the features of triangles `tris`, as
    /// `(local feature, touch)`, sorted by feature.
    pub fn touches(&self, r: Vec3, rad: f64, tris: &[u32]) -> Vec<(u32, Touch)> {
        let mut out = Vec::new();
        self.touches_each(r, rad, f64::INFINITY, tris.iter().copied(), |f, t| out.push((f, t)));
        out
    }

    /// The gap between a sphere (`r`, `rad`) and triangle `t`.
    pub fn gap(&self, t: usize, r: Vec3, rad: f64) -> f64 {
        let (q, _) = self.nearest(t, r);
        norm(sub(q, r)) - rad
    }

    /// |distance of `r` from triangle `t`'s plane|, a lower bound of its distance from `t`.
    #[inline]
    fn plane_distance(&self, t: usize, r: Vec3) -> f64 {
        (dot(self.normal[t], r) - self.offset[t]).abs()
    }

    /// [`touches`](Self::touches) with a gap below `within` only, each handed to `emit` in
    /// feature order; no allocation for up to 32 triangles (the step calls it for every sphere
    /// near a mesh). A triangle whose plane is `within` or farther from the sphere is skipped
    /// whole: its features are at least that far too.
    pub fn touches_each(&self, r: Vec3, rad: f64, within: f64, tris: impl ExactSizeIterator<Item = u32>, mut emit: impl FnMut(u32, Touch)) {
        const STACK: usize = 32;
        let n = tris.len();
        // (feature, dist², touch) per triangle, and the features each triangle rules out
        let (mut found_s, mut shadow_s) = ([(u32::MAX, 0.0, Touch::default()); STACK], [u32::MAX; 6 * STACK]);
        let (mut found_h, mut shadow_h) = (Vec::new(), Vec::new());
        let (found, shadowed): (&mut [(u32, f64, Touch)], &mut [u32]) = if n <= STACK {
            (&mut found_s[..n], &mut shadow_s[..6 * n])
        } else {
            found_h.resize(n, (u32::MAX, 0.0, Touch::default()));
            shadow_h.resize(6 * n, u32::MAX);
            (&mut found_h[..], &mut shadow_h[..])
        };
        let (mut nf, mut ns) = (0, 0);
        for t in tris {
            let tu = t as usize;
            if self.plane_distance(tu, r) - rad >= within {
                continue;
            }
            let (q, region) = self.nearest(tu, r);
            let f = match region {
                Region::Inside => self.group[tu],
                Region::Edge(k) => self.edge_feature[tu][k as usize],
                Region::Vertex(k) => self.vertex_feature[self.triangles[tu][k as usize] as usize],
            };
            // A nearest point inside the triangle, or on an edge or vertex inside its flat
            // face with the centre right above it, is the face's; one on an inner edge off to
            // the side is no feature's (the triangle across that edge decides)
            let feature = if f >= self.groups {
                Some((f, touch_point(r, rad, q)))
            } else if region == Region::Inside || self.above(f, r, q) {
                Some((f, self.face_touch(f, r, rad)))
            } else {
                None
            };
            // this triangle's other real edges and vertices are not where it is nearest
            let mine = feature.map_or(u32::MAX, |x| x.0);
            for k in 0..3 {
                let e = self.edge_feature[tu][k];
                if e >= self.groups && e != mine {
                    shadowed[ns] = e;
                    ns += 1;
                }
                let v = self.vertex_feature[self.triangles[tu][k] as usize];
                if v >= self.groups && v != mine {
                    shadowed[ns] = v;
                    ns += 1;
                }
            }
            if let Some((f, touch)) = feature {
                let d = sub(q, r);
                found[nf] = (f, dot(d, d), touch);
                nf += 1;
            }
        }
        if nf == 0 {
            return;
        }
        let (found, shadowed) = (&mut found[..nf], &mut shadowed[..ns]);
        shadowed.sort_unstable();
        found.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut last = u32::MAX;
        for &(f, _, t) in found.iter() {
            if f == last || (f >= self.groups && shadowed.binary_search(&f).is_ok()) {
                continue;
            }
            last = f;
            emit(f, t);
        }
    }

    /// Whether a sphere (`r`, `rad`) overlaps the mesh or, for a closed mesh, lies outside it.
    pub fn overlaps(&self, r: Vec3, rad: f64) -> bool {
        self.any_within(r, rad) || (self.closed && !self.contains(r))
    }

    /// For a closed mesh: whether `r` lies inside (crossings of a ray, odd). The ray runs along
    /// +x from `r` moved by ~10⁻⁷ of the mesh's size across it (so that it meets no edge of an
    /// axis-aligned mesh), through the grid's row of cells only.
    fn contains(&self, r: Vec3) -> bool {
        let (g, size) = (&self.grid.bins, self.grid.size);
        if g.is_empty() {
            return false;
        }
        let o = [r[0], r[1] + 3.183_098_861_837_907e-8 * size, r[2] + 2.718_281_828_459_045e-8 * size];
        let cell = |x: f64, a: usize| ((x - g.lower[a]) / g.h[a]).floor();
        let (cy, cz) = (cell(o[1], 1), cell(o[2], 2));
        if cy < 0.0 || cz < 0.0 || cy >= g.dims[1] as f64 || cz >= g.dims[2] as f64 {
            return false;
        }
        let (cy, cz) = (cy as usize, cz as usize);
        let cx0 = cell(o[0], 0).max(0.0) as usize;
        let mut seen: Vec<u32> = Vec::new();
        for cx in cx0.min(g.dims[0])..g.dims[0] {
            seen.extend_from_slice(g.at(g.index([cx, cy, cz])));
        }
        seen.sort_unstable();
        seen.dedup();
        let mut crossings = 0;
        for &t in &seen {
            let [a, b, c] = self.triangles[t as usize].map(|k| self.vertices[k as usize]);
            // Möller–Trumbore with the direction (1, 0, 0)
            let (e1, e2) = (sub(b, a), sub(c, a));
            let p = [0.0, -e2[2], e2[1]];
            let det = dot(e1, p);
            if det.abs() < 1e-300 {
                continue;
            }
            let s = sub(o, a);
            let u = dot(s, p) / det;
            let q = cross(s, e1);
            let v = q[0] / det;
            let tt = dot(e2, q) / det;
            if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && tt > 0.0 {
                crossings += 1;
            }
        }
        crossings % 2 == 1
    }

    /// Whether `r` lies right above point `q` of group `g`'s plane (its offset from `q` along
    /// the plane below 1e-12 of the mesh's size).
    fn above(&self, g: u32, r: Vec3, q: Vec3) -> bool {
        let n = self.group_normal[g as usize];
        let d = sub(r, q);
        let side = sub(d, scale(n, dot(d, n)));
        norm(side) <= 1e-12 * self.grid.size
    }

    /// The contact with group `g`'s plane (the face on the centre's side).
    fn face_touch(&self, g: u32, r: Vec3, rad: f64) -> Touch {
        let (n, p) = (self.group_normal[g as usize], self.group_point[g as usize]);
        let s = dot(sub(r, p), n);
        let toward = if s >= 0.0 { scale(n, -1.0) } else { n };
        Touch { gap: s.abs() - rad, n: toward, point: sub(r, scale(n, s)), allowed: true }
    }

    /// The nearest point of triangle `t` to `p`, and its region.
    fn nearest(&self, t: usize, p: Vec3) -> (Vec3, Region) {
        let [a, b, c] = self.triangles[t].map(|k| self.vertices[k as usize]);
        let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
        let (d1, d2) = (dot(ab, ap), dot(ac, ap));
        if d1 <= 0.0 && d2 <= 0.0 {
            return (a, Region::Vertex(0));
        }
        let bp = sub(p, b);
        let (d3, d4) = (dot(ab, bp), dot(ac, bp));
        if d3 >= 0.0 && d4 <= d3 {
            return (b, Region::Vertex(1));
        }
        let vc = d1 * d4 - d3 * d2;
        if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            let v = d1 / (d1 - d3);
            return (add(a, scale(ab, v)), Region::Edge(0));
        }
        let cp = sub(p, c);
        let (d5, d6) = (dot(ab, cp), dot(ac, cp));
        if d6 >= 0.0 && d5 <= d6 {
            return (c, Region::Vertex(2));
        }
        let vb = d5 * d2 - d1 * d6;
        if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            let w = d2 / (d2 - d6);
            return (add(a, scale(ac, w)), Region::Edge(2));
        }
        let va = d3 * d6 - d5 * d4;
        if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
            return (add(b, scale(sub(c, b), w)), Region::Edge(1));
        }
        let denom = 1.0 / (va + vb + vc);
        let (v, w) = (vb * denom, vc * denom);
        (add(add(a, scale(ab, v)), scale(ac, w)), Region::Inside)
    }
}

/// Lower and upper corners of `vertices`.
fn bounds_of(vertices: &[Vec3]) -> (Vec3, Vec3) {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for v in vertices {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a]);
            hi[a] = hi[a].max(v[a]);
        }
    }
    (lo, hi)
}

impl Grid {
    /// Cells of about the mean triangle size (at most ~4 per triangle), each listing the
    /// triangles whose bounding box meets it.
    fn build(vertices: &[Vec3], triangles: &[[u32; 3]]) -> Grid {
        let (lo, hi) = bounds_of(vertices);
        if triangles.is_empty() {
            return Grid::default();
        }
        let ext = sub(hi, lo);
        let size = ext[0].max(ext[1]).max(ext[2]).max(1e-300);
        let mean = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| vertices[k as usize]);
                norm(sub(b, a)).max(norm(sub(c, a))).max(norm(sub(c, b)))
            })
            .sum::<f64>()
            / triangles.len() as f64;
        let mut h = mean.max(size * 1e-6);
        let dims = loop {
            let d: [usize; 3] = std::array::from_fn(|a| ((ext[a] / h).ceil() as usize).max(1));
            if d[0] * d[1] * d[2] <= 4 * triangles.len() + 64 {
                break d;
            }
            h *= 1.26;
        };
        let mut bins = Bins::new(lo, [h; 3], dims);
        let mut pairs: Vec<(usize, u32)> = Vec::new();
        for (t, tri) in triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|k| vertices[k as usize]);
            let tlo: Vec3 = std::array::from_fn(|k| a[k].min(b[k]).min(c[k]));
            let thi: Vec3 = std::array::from_fn(|k| a[k].max(b[k]).max(c[k]));
            let (c0, c1) = (bins.cell_of(tlo), bins.cell_of(thi));
            for z in c0[2]..=c1[2] {
                for y in c0[1]..=c1[1] {
                    for x in c0[0]..=c1[0] {
                        pairs.push((bins.index([x, y, z]), t as u32));
                    }
                }
            }
        }
        bins.fill(&pairs);
        Grid { bins, size }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit cube [0, 1]³ as 12 triangles.
    pub(crate) fn cube() -> Mesh {
        let v: Vec<Vec3> = (0..8).map(|c| [(c & 1) as f64, (c >> 1 & 1) as f64, (c >> 2 & 1) as f64]).collect();
        let quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        Mesh::new(v, t)
    }

    fn all(m: &Mesh) -> Vec<u32> {
        (0..m.triangles.len() as u32).collect()
    }

    #[test]
    fn cube_has_six_faces_twelve_edges_eight_vertices() {
        let m = cube();
        assert_eq!(m.groups(), 6);
        assert_eq!(m.features(), 6 + 12 + 8);
        assert!(m.is_closed());
        assert!(m.contains([0.5, 0.5, 0.5]) && !m.contains([1.5, 0.5, 0.5]));
    }

    #[test]
    fn one_contact_on_the_diagonal_of_a_face() {
        let m = cube();
        // above the floor's diagonal (x = y), inside the cube
        let t = m.touches([0.3, 0.3, 0.1], 0.12, &all(&m));
        let close: Vec<_> = t.iter().filter(|x| x.1.gap < 0.05).collect();
        assert_eq!(close.len(), 1, "{t:?}");
        assert!((close[0].1.gap + 0.02).abs() < 1e-15 && close[0].1.n == [0.0, 0.0, -1.0]);
    }

    #[test]
    fn corner_inside_gives_three_faces_outside_one_vertex() {
        let m = cube();
        let inside = m.touches([0.1, 0.1, 0.1], 0.1, &all(&m));
        let close: Vec<_> = inside.iter().filter(|x| x.1.gap < 1e-12).collect();
        assert_eq!(close.len(), 3, "{inside:?}");
        let outside = m.touches([-0.1, -0.1, -0.1], 0.2, &all(&m));
        let close: Vec<_> = outside.iter().filter(|x| x.1.gap < 0.0).collect();
        assert_eq!(close.len(), 1, "{outside:?}");
        assert!(close[0].0 >= m.groups() + 12, "a vertex feature");
        let s = 1.0 / 3f64.sqrt();
        assert!(close[0].1.n.iter().all(|&x| (x - s).abs() < 1e-12));
    }

    #[test]
    fn outside_edge_is_one_contact() {
        let m = cube();
        let t = m.touches([0.5, -0.1, -0.1], 0.2, &all(&m));
        let close: Vec<_> = t.iter().filter(|x| x.1.gap < 0.0).collect();
        assert_eq!(close.len(), 1, "{t:?}");
        let s = 1.0 / 2f64.sqrt();
        assert!((close[0].1.n[1] - s).abs() < 1e-12 && (close[0].1.n[2] - s).abs() < 1e-12);
    }

    #[test]
    fn near_finds_the_triangles_within_reach() {
        let m = cube();
        let mut out = Vec::new();
        m.near([0.5, 0.5, 0.05], 0.1, 3, &mut out);
        // the floor's two triangles only
        assert_eq!(out.len(), 2, "{out:?}");
        assert!(out.iter().all(|&(w, t)| w == 3 && m.group[t as usize] == m.group[out[0].1 as usize]));
    }
}
