//! Decimated copies of the robot's visual meshes for the `decimated` visual profile.
//!
//! The CPU renderer (Mesa llvmpipe) spends most of an env step on the ~31 000 triangles of
//! each ViperX-300S arm's meshes (issue 14). Vertex clustering with quadric-error
//! representatives (Lindstrom 2000): the mesh's vertices are binned into a grid of cubic
//! cells, each cell's vertices merge into the point that best keeps the planes of the faces
//! around them, and faces that collapse are dropped. The cell size is searched so that a
//! given fraction of the faces stays. Only visual geoms use the copies; collision geometry
//! keeps the full meshes, so the physics is unchanged.
//!
//! Units: whatever the STL file uses (the ViperX meshes are in millimetres; MJCF scales them).

use crate::SimError;
use std::collections::HashMap;
use std::path::Path;

/// A point or direction in the mesh's units.
pub type Point = [f64; 3];

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<Point>,
    /// Counter-clockwise vertex triples, outward normals.
    pub faces: Vec<[u32; 3]>,
}

/// Reads a binary STL file and welds its corners that share a position.
pub fn read_stl(path: &Path) -> Result<Mesh, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io("reading", path, e))?;
    parse_stl(&bytes).ok_or_else(|| {
        SimError::InvalidConfig(format!(
            "{} is not a binary STL file (80-byte header, count, 50-byte triangles)",
            path.display()
        ))
    })
}

/// Parses binary STL bytes (`None` when they are not), welding equal corners.
pub fn parse_stl(bytes: &[u8]) -> Option<Mesh> {
    let count = u32::from_le_bytes(bytes.get(80..84)?.try_into().ok()?) as usize;
    if bytes.len() != 84 + 50 * count {
        return None;
    }
    let mut mesh = Mesh::default();
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    for t in 0..count {
        let record = &bytes[84 + 50 * t..84 + 50 * (t + 1)];
        let mut face = [0u32; 3];
        for (c, slot) in face.iter_mut().enumerate() {
            let mut bits = [0u32; 3];
            let mut p = [0.0; 3];
            for k in 0..3 {
                let at = 12 + 12 * c + 4 * k;
                bits[k] = u32::from_le_bytes(record[at..at + 4].try_into().ok()?);
                p[k] = f32::from_bits(bits[k]) as f64;
            }
            *slot = *index.entry(bits).or_insert_with(|| {
                mesh.vertices.push(p);
                (mesh.vertices.len() - 1) as u32
            });
        }
        mesh.faces.push(face);
    }
    Some(mesh)
}

/// Binary STL bytes of `mesh`, with each face's normal.
pub fn stl_bytes(mesh: &Mesh) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out[..22].copy_from_slice(b"fovea decimated mesh  ");
    out.extend_from_slice(&(mesh.faces.len() as u32).to_le_bytes());
    for f in &mesh.faces {
        let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
        let n = normalized(cross(sub(b, a), sub(c, a)));
        for p in [n, a, b, c] {
            for v in p {
                out.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

/// `mesh` simplified by vertex clustering in cubic cells of side `cell`.
pub fn cluster(mesh: &Mesh, cell: f64) -> Mesh {
    let key = |p: Point| p.map(|v| (v / cell).floor() as i64);
    // Each cell's quadric (A, b, c of pᵀAp + 2bᵀp + c), vertex sum and count.
    #[derive(Default, Clone)]
    struct Cell {
        a: [[f64; 3]; 3],
        b: Point,
        sum: Point,
        n: usize,
        lo: Point,
        hi: Point,
    }
    let mut cells: HashMap<[i64; 3], usize> = HashMap::new();
    let mut data: Vec<Cell> = Vec::new();
    let cell_of: Vec<usize> = mesh
        .vertices
        .iter()
        .map(|&p| {
            let k = key(p);
            *cells.entry(k).or_insert_with(|| {
                let lo = k.map(|i| i as f64 * cell);
                data.push(Cell { lo, hi: lo.map(|v| v + cell), ..Cell::default() });
                data.len() - 1
            })
        })
        .collect();
    for (v, &c) in cell_of.iter().enumerate() {
        let d = &mut data[c];
        d.sum = add(d.sum, mesh.vertices[v]);
        d.n += 1;
    }
    for f in &mesh.faces {
        let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
        let normal = cross(sub(b, a), sub(c, a));
        let area2 = norm(normal);
        if area2 == 0.0 {
            continue;
        }
        let n = normal.map(|v| v / area2);
        let d = -dot(n, a);
        for &i in f {
            let q = &mut data[cell_of[i as usize]];
            for r in 0..3 {
                for s in 0..3 {
                    q.a[r][s] += area2 * n[r] * n[s];
                }
                q.b[r] += area2 * n[r] * d;
            }
        }
    }
    let vertices: Vec<Point> = data
        .iter()
        .map(|d| {
            let mean = d.sum.map(|v| v / d.n as f64);
            match solve3(d.a, d.b.map(|v| -v)) {
                Some(p) if (0..3).all(|k| p[k] >= d.lo[k] && p[k] <= d.hi[k]) => p,
                _ => mean,
            }
        })
        .collect();
    let mut seen = std::collections::HashSet::new();
    let faces = mesh
        .faces
        .iter()
        .map(|f| f.map(|i| cell_of[i as usize] as u32))
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .filter(|f| {
            let mut sorted = *f;
            sorted.sort_unstable();
            seen.insert(sorted)
        })
        .collect();
    compact(Mesh { vertices, faces })
}

/// `mesh` simplified to at most `fraction` of its faces (and as close to it as a search over
/// cell sizes gets, within 16 halvings).
pub fn decimate(mesh: &Mesh, fraction: f64) -> Mesh {
    let target = (mesh.faces.len() as f64 * fraction).ceil() as usize;
    let (lo, hi) = bounds(mesh);
    let diagonal = norm(sub(hi, lo)).max(f64::MIN_POSITIVE);
    // Cell sizes between a hair and the whole mesh: small keeps too many faces, large too few.
    let (mut small, mut large) = (diagonal * 1e-4, diagonal);
    let mut best = cluster(mesh, large);
    for _ in 0..16 {
        let mid = (small * large).sqrt();
        let m = cluster(mesh, mid);
        if m.faces.len() <= target {
            best = m;
            large = mid;
        } else {
            small = mid;
        }
    }
    best
}

/// Writes the decimated copy of the STL file `from` at `to`, atomically (temp file + rename).
pub fn write_decimated(from: &Path, to: &Path, fraction: f64) -> Result<(), SimError> {
    let mesh = decimate(&read_stl(from)?, fraction);
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir).map_err(|e| SimError::io("creating", dir, e))?;
    }
    // Unique per process and call: environments made in parallel may write the same copy.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = to.with_extension(format!("stl.tmp{}-{call}", std::process::id()));
    std::fs::write(&tmp, stl_bytes(&mesh)).map_err(|e| SimError::io("writing", &tmp, e))?;
    std::fs::rename(&tmp, to).map_err(|e| SimError::io("renaming", &tmp, e))
}

/// Drops the vertices no face uses.
fn compact(mesh: Mesh) -> Mesh {
    let mut new_index = vec![u32::MAX; mesh.vertices.len()];
    let mut vertices = Vec::new();
    let faces = mesh
        .faces
        .iter()
        .map(|f| {
            f.map(|i| {
                if new_index[i as usize] == u32::MAX {
                    new_index[i as usize] = vertices.len() as u32;
                    vertices.push(mesh.vertices[i as usize]);
                }
                new_index[i as usize]
            })
        })
        .collect();
    Mesh { vertices, faces }
}

/// The axis-aligned bounds of the mesh's vertices.
pub fn bounds(mesh: &Mesh) -> (Point, Point) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &mesh.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Solves `a x = b` (`None` when `a` is near singular).
fn solve3(a: [[f64; 3]; 3], b: Point) -> Option<Point> {
    let det = dot(a[0], cross(a[1], a[2]));
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || det.abs() < 1e-9 * scale.powi(3) {
        return None;
    }
    // Cramer's rule (a is symmetric, rows = columns).
    let col = |k: usize, with: Point| {
        let mut m = a;
        for r in 0..3 {
            m[r][k] = with[r];
        }
        dot(m[0], cross(m[1], m[2]))
    };
    Some([col(0, b) / det, col(1, b) / det, col(2, b) / det])
}

fn add(a: Point, b: Point) -> Point {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: Point, b: Point) -> Point {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: Point) -> f64 {
    dot(a, a).sqrt()
}
fn normalized(a: Point) -> Point {
    let n = norm(a);
    if n == 0.0 {
        a
    } else {
        a.map(|v| v / n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube's surface, each face a `k`×`k` grid of squares (two triangles each).
    fn grid_cube(k: usize) -> Mesh {
        let mut m = Mesh::default();
        let mut index = HashMap::new();
        let mut vertex = |p: Point, m: &mut Mesh| -> u32 {
            let key = p.map(|v| (v * 1e6).round() as i64);
            *index.entry(key).or_insert_with(|| {
                m.vertices.push(p);
                (m.vertices.len() - 1) as u32
            })
        };
        let step = 1.0 / k as f64;
        // (normal axis, side) pairs; u, v span the face so that u × v points outward.
        for axis in 0..3 {
            for side in [0.0, 1.0] {
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                for i in 0..k {
                    for j in 0..k {
                        let corner = |di: usize, dj: usize| {
                            let mut p = [0.0; 3];
                            p[axis] = side;
                            p[u] = (i + di) as f64 * step;
                            p[v] = (j + dj) as f64 * step;
                            p
                        };
                        let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)]
                            .map(|p| vertex(p, &mut m));
                        let (t1, t2) = if side == 1.0 {
                            ([q[0], q[1], q[2]], [q[0], q[2], q[3]])
                        } else {
                            ([q[0], q[2], q[1]], [q[0], q[3], q[2]])
                        };
                        m.faces.push(t1);
                        m.faces.push(t2);
                    }
                }
            }
        }
        m
    }

    #[test]
    fn stl_bytes_read_back_welded() {
        let cube = grid_cube(2);
        let read = parse_stl(&stl_bytes(&cube)).unwrap();
        assert_eq!(read.faces.len(), cube.faces.len());
        // 6 faces × 9 grid points, shared edges and corners welded: 26 distinct points.
        assert_eq!(read.vertices.len(), 26);
        assert!(parse_stl(&[0u8; 90]).is_none(), "a length that does not match the count");
    }

    #[test]
    fn a_fine_cube_clusters_to_its_corners() {
        // 8×8 squares per face: 768 triangles. Cells a bit larger than the cube's half put
        // every vertex in one of 8 cells, whose quadric optimum is the cube's corner.
        let cube = grid_cube(8);
        assert_eq!(cube.faces.len(), 768);
        let m = cluster(&cube, 0.5 + 1e-9);
        assert_eq!(m.vertices.len(), 8, "{:?}", m.vertices);
        // Each side of the cube keeps triangles between its four corners only.
        assert!((12..=24).contains(&m.faces.len()), "{} faces", m.faces.len());
        for p in &m.vertices {
            for v in p {
                assert!(v.abs() < 1e-9 || (v - 1.0).abs() < 1e-9, "{p:?} is not a corner");
            }
        }
        assert_eq!(bounds(&m), ([0.0; 3], [1.0; 3]), "the shape keeps its extent");
    }

    #[test]
    fn decimation_keeps_at_most_the_fraction_asked() {
        let cube = grid_cube(12);
        let m = decimate(&cube, 0.25);
        assert!(m.faces.len() <= cube.faces.len() / 4, "{} of {}", m.faces.len(), cube.faces.len());
        assert!(m.faces.len() >= 12, "a closed shape is left: {}", m.faces.len());
        let (lo, hi) = bounds(&m);
        for k in 0..3 {
            assert!(lo[k] > -1e-6 && hi[k] < 1.0 + 1e-6, "{lo:?} {hi:?}");
        }
    }
}
