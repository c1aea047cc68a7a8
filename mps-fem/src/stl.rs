//! Triangle meshes from STL files: reading (binary and ASCII, through
//! stl_io), checking and the few repairs mps-gen offers.
//!
//! Reading never trusts the file: a binary STL's triangle count is checked
//! against the file's length before anything is read (84 + 50 n bytes), so
//! a lying header cannot make it allocate; non-finite coordinates are
//! refused with the triangle's number; an ASCII file's bad number is
//! reported with its facet and line. Vertices are merged when their
//! coordinates are bitwise equal (after the f32 -> f64 conversion, with
//! -0 taken as 0).
//!
//! Checking ([`Mesh::check`]) counts, per undirected edge, its uses in
//! each direction: an edge used once is open (a hole), twice in the same
//! direction misoriented (a flipped triangle), more than twice
//! non-manifold. A mesh mps-gen can fill is *balanced*: every edge is used
//! as often in one direction as in the other, which makes the winding
//! number of every point off the surface well defined; its signed volume
//! must be positive (outward normals). Degenerate triangles are those with
//! a repeated vertex ("collapsed") or an area below 1e-12 of the squared
//! bounding-box diagonal (a relative threshold: stl_io's `validate()` uses
//! an absolute one, too strict in metres).
//!
//! Repairs, each only when asked: [`Mesh::clean`] (always: drops collapsed
//! triangles and duplicate triangles; an opposite-facing duplicate pair is
//! an internal double wall and both go), [`Mesh::mirror`] (a half hull open
//! at a symmetry plane), [`Mesh::orient`] (consistent orientation across
//! edges), [`Mesh::cap`] (closes holes by triangulating their outline: an
//! open deck), [`Mesh::outward`] (flips closed components of negative
//! volume). A cavity (an inner shell) would be turned inside out by
//! `outward`: hulls have none.

use std::collections::HashMap;
use std::path::Path;

/// A triangle mesh (m).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// How a file was stored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Format {
    Ascii,
    Binary,
}

/// A mesh read from a file, and what the reader noticed.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub mesh: Mesh,
    pub format: Format,
    pub warnings: Vec<String>,
}

/// A defect that stops mps-gen, and what fixes it.
#[derive(Clone, Debug, PartialEq)]
pub struct Defect {
    /// What is wrong, with where.
    pub what: String,
    /// The option that fixes it, or what to do.
    pub fix: String,
}

impl std::fmt::Display for Defect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}; {}", self.what, self.fix)
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// `[x, y, z]` with a fixed number of decimals.
pub fn fmt3(p: [f64; 3]) -> String {
    format!("({:.6}, {:.6}, {:.6})", p[0], p[1], p[2])
}

const AXES: [&str; 3] = ["x", "y", "z"];

// ---------------------------------------------------------------- reading

/// Reads an STL file, or stdin for `-`. Messages start with the file name.
pub fn read_path(path: &Path) -> Result<Loaded, String> {
    let (shown, bytes) = crate::frame::read_input(path)?;
    parse(&bytes).map_err(|e| format!("{shown}: {e}"))
}

/// The name used in messages: the path, or `<stdin>`.
pub fn display_name(path: &Path) -> String {
    if path.as_os_str() == "-" {
        "<stdin>".into()
    } else {
        path.display().to_string()
    }
}

/// Parses STL bytes (binary or ASCII).
pub fn parse(bytes: &[u8]) -> Result<Loaded, String> {
    if bytes.is_empty() {
        return Err("empty file (0 bytes): not an STL".into());
    }
    let mut warnings = Vec::new();
    let claimed = (bytes.len() >= 84)
        .then(|| u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64);
    let exact_binary = claimed.is_some_and(|n| 84 + 50 * n == bytes.len() as u64);
    let first = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(0);
    let looks_ascii = bytes[first..].starts_with(b"solid");
    let (triangles, format) = if !exact_binary && looks_ascii {
        (parse_ascii(bytes, &mut warnings)?, Format::Ascii)
    } else if let Some(n) = claimed {
        let need = 84 + 50 * n;
        let len = bytes.len() as u64;
        if need > len {
            return Err(format!(
                "binary STL: the header says {n} triangles ({need} bytes) but the file has {len} bytes: truncated, or a corrupt triangle count"
            ));
        }
        if need < len {
            warnings.push(format!(
                "{} bytes after the {n} triangles the header announces are ignored",
                len - need
            ));
        }
        (parse_binary(&bytes[..need as usize])?, Format::Binary)
    } else {
        return Err(format!(
            "{} bytes: too short for a binary STL (an 84-byte header) and not ASCII STL (no `solid`)",
            bytes.len()
        ));
    };
    if triangles.is_empty() {
        return Err(format!(
            "{} STL with no triangles",
            if format == Format::Ascii {
                "ASCII"
            } else {
                "binary"
            }
        ));
    }
    Ok(Loaded {
        mesh: Mesh::from_triangles(&triangles),
        format,
        warnings,
    })
}

fn parse_binary(bytes: &[u8]) -> Result<Vec<[[f32; 3]; 3]>, String> {
    // Blank the header, so that stl_io does not take a binary file whose
    // header starts with "solid " for ASCII.
    let mut copy = bytes.to_vec();
    copy[..80].fill(0);
    let mut cur = std::io::Cursor::new(copy);
    let reader = stl_io::create_stl_reader(&mut cur).map_err(|e| format!("binary STL: {e}"))?;
    let mut out = Vec::new();
    for (i, t) in reader.enumerate() {
        let t = t.map_err(|e| format!("binary STL: triangle {}: {e}", i + 1))?;
        let v = t.vertices.map(|v| v.0);
        if let Some(x) = v.iter().flatten().find(|x| !x.is_finite()) {
            return Err(format!(
                "binary STL: triangle {} has a non-finite coordinate ({x}): NaN coordinates",
                i + 1
            ));
        }
        out.push(v);
    }
    Ok(out)
}

/// The line (from 1) of each line-start `facet` keyword.
fn facet_lines(text: &str) -> Vec<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.split_whitespace().next() == Some("facet"))
        .map(|(i, _)| i + 1)
        .collect()
}

fn parse_ascii(bytes: &[u8], warnings: &mut Vec<String>) -> Result<Vec<[[f32; 3]; 3]>, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        format!(
            "ASCII STL (it starts with `solid`) with a non-text byte at offset {}; a binary STL whose header starts with `solid` must have exactly 84 + 50 x (triangle count) bytes",
            e.valid_up_to()
        )
    })?;
    // Solids start at lines whose first word is `solid`.
    let mut starts = Vec::new();
    let mut offset = 0usize;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if line.split_whitespace().next() == Some("solid") {
            starts.push((offset, i));
        }
        offset += line.len();
    }
    if starts.len() > 1 {
        warnings.push(format!(
            "{} solids in one ASCII file: all are read",
            starts.len()
        ));
    }
    let mut out = Vec::new();
    for (k, &(begin, line0)) in starts.iter().enumerate() {
        let end = starts.get(k + 1).map_or(text.len(), |s| s.0);
        let chunk = &text[begin..end];
        // stl_io wants the first line to start with "solid " exactly.
        let body = chunk.split_once('\n').map_or("", |x| x.1);
        let mut fixed = String::with_capacity(chunk.len() + 20);
        fixed.push_str("solid mesh\n");
        fixed.push_str(body);
        if !body.split_whitespace().any(|w| w == "endsolid") {
            warnings.push(format!(
                "the solid starting at line {} has no `endsolid`",
                line0 + 1
            ));
            fixed.push_str("\nendsolid mesh\n");
        }
        let facets = facet_lines(chunk);
        let mut cur = std::io::Cursor::new(fixed.into_bytes());
        let reader = stl_io::create_stl_reader(&mut cur).map_err(|e| format!("ASCII STL: {e}"))?;
        for (i, t) in reader.enumerate() {
            match t {
                Ok(t) => out.push(t.vertices.map(|v| v.0)),
                Err(e) => {
                    let at = facets.get(i).map(|&l| l + line0);
                    let mut msg = format!("ASCII STL: facet {}", out.len() + 1);
                    if let Some(l) = at {
                        msg += &format!(" (from line {l})");
                    }
                    let mut detail = e.to_string();
                    if let Some(l) = at {
                        if let Some(bad) = bad_number(text, l) {
                            detail = format!("a bad number `{bad}` ({detail})");
                        }
                    }
                    return Err(format!("{msg}: {detail}"));
                }
            }
        }
    }
    Ok(out)
}

/// The first token after `normal` or `vertex` in the 7 lines from `line`
/// (from 1) that is not a finite f32.
fn bad_number(text: &str, line: usize) -> Option<String> {
    for l in text.lines().skip(line - 1).take(7) {
        let mut toks = l.split_whitespace();
        let Some(first) = toks.next() else { continue };
        let nums: Vec<&str> = match first {
            "facet" => toks.skip(1).collect(),
            "vertex" => toks.collect(),
            _ => continue,
        };
        for t in nums {
            if !t.parse::<f32>().is_ok_and(|x| x.is_finite()) {
                return Some(t.chars().take(40).collect());
            }
        }
    }
    None
}

// ------------------------------------------------------------------- mesh

/// The undirected edge key and whether (a, b) runs forward along it.
fn edge_key(a: u32, b: u32) -> (u64, bool) {
    if a < b {
        (((a as u64) << 32) | b as u64, true)
    } else {
        (((b as u64) << 32) | a as u64, false)
    }
}

/// Per undirected edge: uses forward (low -> high index), backward, and
/// the triangles that use it (up to two kept).
#[derive(Clone, Copy, Default)]
struct EdgeUse {
    fwd: u32,
    bwd: u32,
    tris: [u32; 2],
}

/// One hole: a connected set of open edges.
#[derive(Clone, Debug, PartialEq)]
pub struct Hole {
    pub edges: usize,
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub centre: [f64; 3],
    /// The coordinate plane (axis, value) it lies in, if any.
    pub plane: Option<(usize, f64)>,
}

/// Per hole while counting: edges, min, max, sum of vertices, vertices.
type HoleSums = (usize, [f64; 3], [f64; 3], [f64; 3], usize);

/// What [`Mesh::check`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    pub triangles: usize,
    pub vertices: usize,
    pub min: [f64; 3],
    pub max: [f64; 3],
    /// Edges used by one triangle only.
    pub open_edges: usize,
    /// Edges used by two triangles in the same direction.
    pub misoriented_edges: usize,
    /// Edges used by more than two triangles.
    pub nonmanifold_edges: usize,
    /// Edges not used equally often in each direction (open, misoriented
    /// and uneven non-manifold edges).
    pub unbalanced_edges: usize,
    pub first_misoriented: Option<[f64; 3]>,
    pub first_nonmanifold: Option<[f64; 3]>,
    /// Holes, the largest (most edges) first.
    pub holes: Vec<Hole>,
    /// Open edges lying in each coordinate plane through 0 whose triangle
    /// leaves the plane (a cut at a symmetry plane).
    pub open_on_plane: [usize; 3],
    /// Triangles with a repeated vertex.
    pub collapsed: usize,
    /// Triangles of (relative) zero area, not collapsed.
    pub degenerate: usize,
    pub first_degenerate: Option<usize>,
    /// Extra copies of a triangle facing the same way.
    pub duplicates: usize,
    /// Pairs of a triangle and its opposite-facing copy.
    pub opposite_duplicates: usize,
    /// Edge-connected components.
    pub components: usize,
    /// Components of negative signed volume (inside out).
    pub inverted_components: usize,
    /// Signed volume (m^3): positive when the normals point outward.
    pub volume: f64,
    pub area: f64,
}

impl Check {
    pub fn closed(&self) -> bool {
        self.unbalanced_edges == 0
    }

    pub fn oriented(&self) -> bool {
        self.misoriented_edges == 0
    }

    pub fn diagonal(&self) -> f64 {
        norm(sub(self.max, self.min))
    }

    /// The first defect that stops generation, with the option that fixes
    /// it.
    pub fn problem(&self) -> Option<Defect> {
        if self.triangles == 0 {
            return Some(Defect {
                what: "no triangles".into(),
                fix: "check the file".into(),
            });
        }
        let tol = 1e-6 * self.diagonal();
        if self.open_edges > 0 {
            let biggest = &self.holes[0];
            let where_ = format!(
                "the largest hole ({} edges) spans {} to {} around {}",
                biggest.edges,
                fmt3(biggest.min),
                fmt3(biggest.max),
                fmt3(biggest.centre)
            );
            // The coordinate plane through 0 holding the most open edges,
            // with the mesh on one side of it: a symmetry plane.
            let a = (0..3)
                .rev()
                .max_by_key(|&a| self.open_on_plane[a])
                .unwrap_or(1);
            let one_side = self.min[a] >= -tol || self.max[a] <= tol;
            if self.open_on_plane[a] > 0 && one_side {
                let ax = AXES[a];
                if self.open_on_plane[a] == self.open_edges && a == 2 {
                    return Some(Defect {
                        what: format!(
                            "open at the plane z = 0: {} open edges lie on it; {where_}",
                            self.open_edges
                        ),
                        fix: "use --cap to close it (an open deck), or --mirror z if it is half a body".into(),
                    });
                }
                if self.open_on_plane[a] == self.open_edges {
                    return Some(Defect {
                        what: format!(
                            "open at the plane {ax} = 0: {} open edges lie on it (a half hull cut at its symmetry plane?)",
                            self.open_edges
                        ),
                        fix: format!("use --mirror {ax} to complete it by symmetry"),
                    });
                }
                return Some(Defect {
                    what: format!(
                        "open: {} open edges, {} of them on the plane {ax} = 0 (a half hull), {where_}",
                        self.open_edges, self.open_on_plane[a]
                    ),
                    fix: format!("use --mirror {ax} (and --cap for the rest, e.g. an open deck)"),
                });
            }
            return Some(Defect {
                what: format!(
                    "open: {} open edges in {} hole{}; {where_}{}",
                    self.open_edges,
                    self.holes.len(),
                    if self.holes.len() == 1 { "" } else { "s" },
                    match biggest.plane {
                        Some((a, v)) => format!(", in the plane {} = {v:.6}", AXES[a]),
                        None => String::new(),
                    }
                ),
                fix: "use --cap to close it (an open deck)".into(),
            });
        }
        if self.misoriented_edges > 0 {
            return Some(Defect {
                what: format!(
                    "not consistently oriented: {} edges are used twice in the same direction (flipped triangles), the first at {}",
                    self.misoriented_edges,
                    fmt3(self.first_misoriented.unwrap_or_default())
                ),
                fix: "use --fix-normals".into(),
            });
        }
        if self.unbalanced_edges > 0 {
            return Some(Defect {
                what: format!(
                    "{} edges where more than two triangles meet unevenly (non-manifold), the first at {}",
                    self.unbalanced_edges,
                    fmt3(self.first_nonmanifold.unwrap_or_default())
                ),
                fix: "mps-gen cannot repair this: fix the mesh in a mesh tool".into(),
            });
        }
        let scale = self.diagonal().powi(3);
        if self.volume.abs() <= 1e-12 * scale {
            return Some(Defect {
                what: format!("encloses no volume (signed volume {:e} m^3)", self.volume),
                fix: "check the file".into(),
            });
        }
        if self.volume > 0.0 && self.inverted_components > 0 {
            return Some(Defect {
                what: format!(
                    "{} of {} components are inside out (negative volume)",
                    self.inverted_components, self.components
                ),
                fix: "use --fix-normals (a cavity, an inner shell, would be filled)".into(),
            });
        }
        if self.volume < 0.0 {
            return Some(Defect {
                what: format!(
                    "inverted: the normals point inward (signed volume {} m^3)",
                    self.volume
                ),
                fix: "use --fix-normals".into(),
            });
        }
        None
    }

    /// A human-readable report (one item a line).
    pub fn report(&self) -> String {
        let mut s = String::new();
        let ext = sub(self.max, self.min);
        s += &format!(
            "triangles: {}\nvertices: {}\n",
            self.triangles, self.vertices
        );
        s += &format!("bounding box: {} to {}\n", fmt3(self.min), fmt3(self.max));
        s += &format!("extent: {} m\n", fmt3(ext));
        s += &format!(
            "closed: {}\n",
            if self.closed() {
                "yes".to_string()
            } else {
                format!("no ({} unbalanced edges)", self.unbalanced_edges)
            }
        );
        s += &format!(
            "consistently oriented: {}\n",
            if self.oriented() {
                "yes".to_string()
            } else {
                format!(
                    "no ({} edges used twice in the same direction)",
                    self.misoriented_edges
                )
            }
        );
        s += &format!("open edges: {}\n", self.open_edges);
        s += &format!("holes: {}\n", self.holes.len());
        if let Some(h) = self.holes.first() {
            s += &format!(
                "largest hole: {} edges, {} to {}, centre {}{}\n",
                h.edges,
                fmt3(h.min),
                fmt3(h.max),
                fmt3(h.centre),
                match h.plane {
                    Some((a, v)) => format!(", in the plane {} = {v:.6}", AXES[a]),
                    None => String::new(),
                }
            );
        }
        for (ax, &n) in AXES.iter().zip(&self.open_on_plane) {
            if n > 0 {
                s += &format!("open edges on the plane {ax} = 0: {n}\n");
            }
        }
        s += &format!("non-manifold edges: {}\n", self.nonmanifold_edges);
        s += &format!(
            "degenerate triangles: {} ({} with a repeated vertex, {} of zero area{})\n",
            self.collapsed + self.degenerate,
            self.collapsed,
            self.degenerate,
            match self.first_degenerate {
                Some(i) => format!("; the first is triangle {}", i + 1),
                None => String::new(),
            }
        );
        s += &format!(
            "duplicate triangles: {} ({} facing the same way, {} opposite pairs)\n",
            self.duplicates + self.opposite_duplicates,
            self.duplicates,
            self.opposite_duplicates
        );
        s += &format!(
            "components: {}{}\n",
            self.components,
            if self.inverted_components > 0 {
                format!(" ({} inside out)", self.inverted_components)
            } else {
                String::new()
            }
        );
        s += &format!("surface area: {} m^2\n", self.area);
        s += &format!(
            "volume: {} m^3{}\n",
            self.volume,
            if !self.closed() {
                " (the mesh is open: not meaningful)"
            } else if self.volume < 0.0 {
                " (negative: inverted, the normals point inward)"
            } else {
                ""
            }
        );
        let largest = ext.iter().cloned().fold(0.0, f64::max);
        if largest > 100.0 {
            s += &format!(
                "warning: the largest extent is {largest} m: if the hull was drawn in millimetres, use --scale 0.001\n"
            );
        }
        s
    }
}

/// Union-find with path halving.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

impl Mesh {
    /// A mesh from triangle corner coordinates, merging bitwise-equal
    /// vertices.
    pub fn from_triangles(tris: &[[[f32; 3]; 3]]) -> Mesh {
        let mut m = Mesh::default();
        let mut index: HashMap<[u64; 3], u32> = HashMap::new();
        for t in tris {
            let mut ids = [0u32; 3];
            for (k, v) in t.iter().enumerate() {
                let p = [v[0] as f64 + 0.0, v[1] as f64 + 0.0, v[2] as f64 + 0.0];
                let key = p.map(f64::to_bits);
                ids[k] = *index.entry(key).or_insert_with(|| {
                    m.vertices.push(p);
                    (m.vertices.len() - 1) as u32
                });
            }
            m.triangles.push(ids);
        }
        m
    }

    /// Merges bitwise-equal vertices (and drops unused ones).
    pub fn merge_vertices(&mut self) {
        let mut index: HashMap<[u64; 3], u32> = HashMap::new();
        let mut verts = Vec::new();
        let mut map = vec![u32::MAX; self.vertices.len()];
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                let old = *i as usize;
                if map[old] == u32::MAX {
                    let p = self.vertices[old].map(|x| x + 0.0);
                    map[old] = *index.entry(p.map(f64::to_bits)).or_insert_with(|| {
                        verts.push(p);
                        (verts.len() - 1) as u32
                    });
                }
                *i = map[old];
            }
        }
        self.vertices = verts;
    }

    pub fn corners(&self, t: usize) -> [[f64; 3]; 3] {
        self.triangles[t].map(|i| self.vertices[i as usize])
    }

    /// Twice the area vector of triangle t.
    pub fn area_vector(&self, t: usize) -> [f64; 3] {
        let [a, b, c] = self.corners(t);
        cross(sub(b, a), sub(c, a))
    }

    pub fn bbox(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for t in &self.triangles {
            for &i in t {
                let p = self.vertices[i as usize];
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        (lo, hi)
    }

    pub fn diagonal(&self) -> f64 {
        let (lo, hi) = self.bbox();
        norm(sub(hi, lo))
    }

    /// The area below which a triangle counts as degenerate (m^2).
    pub fn area_threshold(&self) -> f64 {
        1e-12 * self.diagonal().powi(2)
    }

    /// Is triangle t degenerate (a repeated vertex, or an area at most
    /// `threshold`, normally [`Mesh::area_threshold`])?
    pub fn is_degenerate(&self, t: usize, threshold: f64) -> bool {
        let [a, b, c] = self.triangles[t];
        a == b || b == c || a == c || 0.5 * norm(self.area_vector(t)) <= threshold
    }

    /// Signed volume (divergence theorem about the bounding-box centre).
    pub fn signed_volume(&self) -> f64 {
        let (lo, hi) = self.bbox();
        let c = [
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ];
        self.volume_about(c, 0..self.triangles.len())
    }

    fn volume_about(&self, c: [f64; 3], tris: impl Iterator<Item = usize>) -> f64 {
        let mut v = 0.0;
        for t in tris {
            let [a, b, d] = self.corners(t);
            v += dot(sub(a, c), cross(sub(b, c), sub(d, c)));
        }
        v / 6.0
    }

    fn edge_uses(&self) -> HashMap<u64, EdgeUse> {
        let mut m: HashMap<u64, EdgeUse> = HashMap::with_capacity(self.triangles.len() * 2);
        for (t, tri) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if a == b {
                    continue;
                }
                let (key, fwd) = edge_key(a, b);
                let e = m.entry(key).or_default();
                let n = e.fwd + e.bwd;
                if n < 2 {
                    e.tris[n as usize] = t as u32;
                }
                if fwd {
                    e.fwd += 1;
                } else {
                    e.bwd += 1;
                }
            }
        }
        m
    }

    fn key_midpoint(&self, key: u64) -> [f64; 3] {
        let (a, b) = ((key >> 32) as usize, (key & 0xffff_ffff) as usize);
        let (p, q) = (self.vertices[a], self.vertices[b]);
        [
            0.5 * (p[0] + q[0]),
            0.5 * (p[1] + q[1]),
            0.5 * (p[2] + q[2]),
        ]
    }

    /// Analyses the mesh as it is (nothing is changed).
    pub fn check(&self) -> Check {
        let (min, max) = self.bbox();
        let diag = norm(sub(max, min));
        let tol = 1e-6 * diag;
        let edges = self.edge_uses();
        let mut c = Check {
            triangles: self.triangles.len(),
            vertices: {
                let mut used = vec![false; self.vertices.len()];
                self.triangles
                    .iter()
                    .flatten()
                    .for_each(|&i| used[i as usize] = true);
                used.iter().filter(|&&u| u).count()
            },
            min,
            max,
            open_edges: 0,
            misoriented_edges: 0,
            nonmanifold_edges: 0,
            unbalanced_edges: 0,
            first_misoriented: None,
            first_nonmanifold: None,
            holes: Vec::new(),
            open_on_plane: [0; 3],
            collapsed: 0,
            degenerate: 0,
            first_degenerate: None,
            duplicates: 0,
            opposite_duplicates: 0,
            components: 0,
            inverted_components: 0,
            volume: self.signed_volume(),
            area: (0..self.triangles.len())
                .map(|t| 0.5 * norm(self.area_vector(t)))
                .sum(),
        };
        let mut open_keys = Vec::new();
        // Sorted for determinism (the first-of reports).
        let mut keys: Vec<&u64> = edges.keys().collect();
        keys.sort_unstable();
        for &key in keys {
            let e = edges[&key];
            let n = e.fwd + e.bwd;
            if e.fwd != e.bwd {
                c.unbalanced_edges += 1;
            }
            if n == 1 {
                c.open_edges += 1;
                open_keys.push(key);
            } else if n == 2 && e.fwd != e.bwd {
                c.misoriented_edges += 1;
                c.first_misoriented.get_or_insert(self.key_midpoint(key));
            } else if n > 2 {
                c.nonmanifold_edges += 1;
                if e.fwd != e.bwd {
                    c.first_nonmanifold.get_or_insert(self.key_midpoint(key));
                }
            }
        }
        // Holes: open edges connected through their vertices.
        let mut parent: Vec<u32> = (0..self.vertices.len() as u32).collect();
        for &key in &open_keys {
            union(&mut parent, (key >> 32) as u32, (key & 0xffff_ffff) as u32);
        }
        let mut holes: HashMap<u32, HoleSums> = HashMap::new();
        let mut counted = vec![false; self.vertices.len()];
        for &key in &open_keys {
            let (a, b) = ((key >> 32) as u32, (key & 0xffff_ffff) as u32);
            let root = find(&mut parent, a);
            let h = holes.entry(root).or_insert((
                0,
                [f64::INFINITY; 3],
                [f64::NEG_INFINITY; 3],
                [0.0; 3],
                0,
            ));
            h.0 += 1;
            for v in [a, b] {
                let p = self.vertices[v as usize];
                for (k, &x) in p.iter().enumerate() {
                    h.1[k] = h.1[k].min(x);
                    h.2[k] = h.2[k].max(x);
                    if !counted[v as usize] {
                        h.3[k] += x;
                    }
                }
                if !counted[v as usize] {
                    counted[v as usize] = true;
                    h.4 += 1;
                }
            }
            // On a cut through a symmetry plane the open edge's triangle
            // leaves the plane (an edge of a face lying in the plane, such
            // as a transom's edge at an open deck, does not count).
            let (p, q) = (self.vertices[a as usize], self.vertices[b as usize]);
            let owner = self.triangles[edges[&key].tris[0] as usize];
            let third = owner
                .iter()
                .find(|&&v| v != a && v != b)
                .map(|&v| self.vertices[v as usize]);
            for k in 0..3 {
                if p[k].abs() <= tol && q[k].abs() <= tol && third.is_some_and(|r| r[k].abs() > tol)
                {
                    c.open_on_plane[k] += 1;
                }
            }
        }
        let mut holes: Vec<Hole> = holes
            .into_values()
            .map(|(edges, lo, hi, sum, nv)| {
                let centre = sum.map(|s| s / nv.max(1) as f64);
                let plane = (0..3)
                    .filter(|&k| hi[k] - lo[k] <= tol)
                    .map(|k| (k, 0.5 * (lo[k] + hi[k])))
                    .next();
                Hole {
                    edges,
                    min: lo,
                    max: hi,
                    centre,
                    plane,
                }
            })
            .collect();
        holes.sort_by(|a, b| {
            b.edges.cmp(&a.edges).then(
                a.centre
                    .partial_cmp(&b.centre)
                    .unwrap_or(std::cmp::Ordering::Equal),
            )
        });
        c.holes = holes;
        // Degenerate and duplicate triangles.
        let thr = self.area_threshold();
        let mut seen: HashMap<[u32; 3], (u32, u32)> = HashMap::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            let [a, b, d] = *tri;
            if a == b || b == d || a == d {
                c.collapsed += 1;
                c.first_degenerate.get_or_insert(t);
                continue;
            }
            if 0.5 * norm(self.area_vector(t)) <= thr {
                c.degenerate += 1;
                c.first_degenerate.get_or_insert(t);
            }
            let (key, parity) = canonical(*tri);
            let e = seen.entry(key).or_insert((0, 0));
            if parity {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
        for &(p, q) in seen.values() {
            let pairs = p.min(q);
            c.opposite_duplicates += pairs as usize;
            c.duplicates += (p + q - 2 * pairs).saturating_sub(1) as usize;
        }
        // Components through edges.
        let mut tp: Vec<u32> = (0..self.triangles.len() as u32).collect();
        for e in edges.values() {
            if e.fwd + e.bwd >= 2 {
                union(&mut tp, e.tris[0], e.tris[1]);
            }
        }
        let centre = [0, 1, 2].map(|a| 0.5 * (min[a] + max[a]));
        let mut vol: HashMap<u32, f64> = HashMap::new();
        for t in 0..self.triangles.len() {
            let v = self.volume_about(centre, std::iter::once(t));
            *vol.entry(find(&mut tp, t as u32)).or_default() += v;
        }
        c.components = vol.len();
        c.inverted_components = vol.values().filter(|&&v| v < 0.0).count();
        c
    }

    /// Drops collapsed triangles (a repeated vertex) and duplicate
    /// triangles: extra same-facing copies, and opposite-facing pairs
    /// (both). Returns the warnings to show.
    pub fn clean(&mut self) -> Vec<String> {
        let mut warnings = Vec::new();
        let before = self.triangles.len();
        self.triangles
            .retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
        let collapsed = before - self.triangles.len();
        if collapsed > 0 {
            warnings.push(format!(
                "{collapsed} degenerate triangles with a repeated vertex: dropped"
            ));
        }
        let mut groups: HashMap<[u32; 3], Vec<(usize, bool)>> = HashMap::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            let (key, parity) = canonical(*tri);
            groups.entry(key).or_default().push((t, parity));
        }
        let mut keep = vec![true; self.triangles.len()];
        let (mut same, mut opposite) = (0usize, 0usize);
        for g in groups.values() {
            if g.len() < 2 {
                continue;
            }
            let p: Vec<usize> = g.iter().filter(|x| x.1).map(|x| x.0).collect();
            let q: Vec<usize> = g.iter().filter(|x| !x.1).map(|x| x.0).collect();
            let pairs = p.len().min(q.len());
            opposite += pairs;
            // Opposite pairs cancel; of what is left, keep one.
            for &t in p.iter().take(pairs).chain(q.iter().take(pairs)) {
                keep[t] = false;
            }
            let rest: Vec<usize> = p
                .iter()
                .skip(pairs)
                .chain(q.iter().skip(pairs))
                .copied()
                .collect();
            for &t in rest.iter().skip(1) {
                keep[t] = false;
                same += 1;
            }
        }
        if same > 0 {
            warnings.push(format!(
                "{same} duplicate triangles (same vertices, same facing): dropped"
            ));
        }
        if opposite > 0 {
            warnings.push(format!(
                "{opposite} pairs of opposite-facing duplicate triangles (an internal double wall): dropped"
            ));
        }
        if same + opposite > 0 {
            let mut k = 0;
            self.triangles.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        let thr = self.area_threshold();
        let degenerate = (0..self.triangles.len())
            .filter(|&t| self.is_degenerate(t, thr))
            .count();
        if degenerate > 0 {
            warnings.push(format!(
                "{degenerate} degenerate triangles of zero area (below {:.1e} m^2): ignored for distances and normals",
                self.area_threshold()
            ));
        }
        warnings
    }

    /// Scales, then rotates (degrees about x, then y, then z, about the
    /// origin), then translates every vertex.
    pub fn transform(&mut self, scale: f64, rotate_deg: [f64; 3], translate: [f64; 3]) {
        let [ax, ay, az] = rotate_deg.map(f64::to_radians);
        let rx = |p: [f64; 3]| {
            [
                p[0],
                ax.cos() * p[1] - ax.sin() * p[2],
                ax.sin() * p[1] + ax.cos() * p[2],
            ]
        };
        let ry = |p: [f64; 3]| {
            [
                ay.cos() * p[0] + ay.sin() * p[2],
                p[1],
                -ay.sin() * p[0] + ay.cos() * p[2],
            ]
        };
        let rz = |p: [f64; 3]| {
            [
                az.cos() * p[0] - az.sin() * p[1],
                az.sin() * p[0] + az.cos() * p[1],
                p[2],
            ]
        };
        let rotate = rotate_deg != [0.0; 3];
        for v in &mut self.vertices {
            let mut p = v.map(|x| x * scale);
            if rotate {
                p = rz(ry(rx(p)));
            }
            *v = [
                p[0] + translate[0],
                p[1] + translate[1],
                p[2] + translate[2],
            ];
        }
    }

    /// Completes a half hull by its mirror image in the plane
    /// `axis` = 0: vertices within 1e-6 of the diagonal of the plane are
    /// put on it, the mirrored triangles are added (reversed, so they face
    /// outward too) and triangles lying in the plane (a closed symmetry
    /// face) are removed.
    pub fn mirror(&mut self, axis: usize) -> Result<(), Defect> {
        let (lo, hi) = self.bbox();
        let tol = 1e-6 * norm(sub(hi, lo));
        let ax = AXES[axis];
        if lo[axis] < -tol && hi[axis] > tol {
            return Err(Defect {
                what: format!(
                    "--mirror {ax}: the mesh lies on both sides of {ax} = 0 ({ax} from {} to {})",
                    lo[axis], hi[axis]
                ),
                fix: format!("mirror only a half hull that ends at {ax} = 0 (or move it there with --translate)"),
            });
        }
        let mut on_plane = 0;
        for v in &mut self.vertices {
            if v[axis].abs() <= tol {
                v[axis] = 0.0;
                on_plane += 1;
            }
        }
        if on_plane == 0 {
            return Err(Defect {
                what: format!(
                    "--mirror {ax}: no vertex lies on the plane {ax} = 0 ({ax} from {} to {})",
                    lo[axis], hi[axis]
                ),
                fix: "the mirror image would be a separate body: move the symmetry plane to 0 with --translate".into(),
            });
        }
        let n = self.vertices.len();
        let mut image = Vec::with_capacity(n);
        for i in 0..n {
            if self.vertices[i][axis] == 0.0 {
                image.push(i as u32);
            } else {
                let mut p = self.vertices[i];
                p[axis] = -p[axis];
                self.vertices.push(p);
                image.push((self.vertices.len() - 1) as u32);
            }
        }
        let vs = &self.vertices;
        self.triangles
            .retain(|t| !t.iter().all(|&i| vs[i as usize][axis] == 0.0));
        let mirrored: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .map(|t| {
                [
                    image[t[0] as usize],
                    image[t[2] as usize],
                    image[t[1] as usize],
                ]
            })
            .collect();
        self.triangles.extend(mirrored);
        self.merge_vertices();
        Ok(())
    }

    /// Orients every edge-connected component consistently (flipping
    /// triangles to agree with the first of the component across edges
    /// shared by two triangles). Returns the number flipped.
    pub fn orient(&mut self) -> Result<usize, Defect> {
        let edges = self.edge_uses();
        let nt = self.triangles.len();
        let mut adj: Vec<Vec<(u32, u64)>> = vec![Vec::new(); nt];
        for (&key, e) in &edges {
            if e.fwd + e.bwd == 2 {
                let (a, b) = (e.tris[0], e.tris[1]);
                if a != b {
                    adj[a as usize].push((b, key));
                    adj[b as usize].push((a, key));
                }
            }
        }
        for a in &mut adj {
            a.sort_unstable();
        }
        let has_fwd = |tri: &[u32; 3], key: u64| -> bool {
            let (lo, hi) = ((key >> 32) as u32, (key & 0xffff_ffff) as u32);
            (0..3).any(|k| tri[k] == lo && tri[(k + 1) % 3] == hi)
        };
        let mut flip: Vec<Option<bool>> = vec![None; nt];
        let mut stack = Vec::new();
        for seed in 0..nt {
            if flip[seed].is_some() {
                continue;
            }
            flip[seed] = Some(false);
            stack.push(seed);
            while let Some(t) = stack.pop() {
                let ft = flip[t].unwrap_or(false);
                for &(n, key) in &adj[t] {
                    let et = has_fwd(&self.triangles[t], key) ^ ft;
                    let want = has_fwd(&self.triangles[n as usize], key) ^ !et;
                    match flip[n as usize] {
                        None => {
                            flip[n as usize] = Some(want);
                            stack.push(n as usize);
                        }
                        Some(f) if f != want => {
                            return Err(Defect {
                                what: format!(
                                    "not orientable (a Moebius-like surface) near {}",
                                    fmt3(self.key_midpoint(key))
                                ),
                                fix:
                                    "--fix-normals cannot repair this: fix the mesh in a mesh tool"
                                        .into(),
                            });
                        }
                        Some(_) => {}
                    }
                }
            }
        }
        let mut flipped = 0;
        for (t, f) in flip.iter().enumerate() {
            if *f == Some(true) {
                self.triangles[t].swap(1, 2);
                flipped += 1;
            }
        }
        Ok(flipped)
    }

    /// Flips every closed edge-connected component of negative signed
    /// volume (call after [`Mesh::orient`]). Returns the number flipped.
    pub fn outward(&mut self) -> usize {
        let edges = self.edge_uses();
        let nt = self.triangles.len();
        let mut tp: Vec<u32> = (0..nt as u32).collect();
        for e in edges.values() {
            if e.fwd + e.bwd >= 2 {
                union(&mut tp, e.tris[0], e.tris[1]);
            }
        }
        let mut comps: HashMap<u32, Vec<usize>> = HashMap::new();
        for t in 0..nt {
            comps.entry(find(&mut tp, t as u32)).or_default().push(t);
        }
        let (lo, hi) = self.bbox();
        let c = [
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ];
        let mut flipped = 0;
        let mut roots: Vec<u32> = comps.keys().copied().collect();
        roots.sort_unstable();
        for r in roots {
            let ts = &comps[&r];
            if self.volume_about(c, ts.iter().copied()) < 0.0 {
                for &t in ts {
                    self.triangles[t].swap(1, 2);
                }
                flipped += 1;
            }
        }
        flipped
    }

    /// Closes every hole by triangulating its outline (ear clipping in the
    /// hole's best-fit plane). The mesh must be consistently oriented.
    /// Returns (holes capped, the largest deviation of an outline from its
    /// plane, m).
    pub fn cap(&mut self) -> Result<(usize, f64), Defect> {
        let edges = self.edge_uses();
        if edges.values().any(|e| e.fwd + e.bwd == 2 && e.fwd != e.bwd) {
            return Err(Defect {
                what:
                    "--cap: the mesh is not consistently oriented, so its holes have no direction"
                        .into(),
                fix: "add --fix-normals".into(),
            });
        }
        // Open edges, directed as their triangle runs them.
        let mut out: HashMap<u32, Vec<u32>> = HashMap::new();
        let mut n_open = 0;
        for tri in &self.triangles {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let (key, _) = edge_key(a, b);
                if edges.get(&key).is_some_and(|e| e.fwd + e.bwd == 1) {
                    out.entry(a).or_default().push(b);
                    n_open += 1;
                }
            }
        }
        if n_open == 0 {
            return Ok((0, 0.0));
        }
        for v in out.values_mut() {
            v.sort_unstable();
        }
        let mut starts: Vec<u32> = out.keys().copied().collect();
        starts.sort_unstable();
        let mut loops: Vec<Vec<u32>> = Vec::new();
        for s in starts {
            while let Some(first) = out.get_mut(&s).and_then(|v| v.pop()) {
                let mut lp = vec![s];
                let mut cur = first;
                let mut guard = 0;
                while cur != s {
                    lp.push(cur);
                    guard += 1;
                    let next = out.get_mut(&cur).and_then(|v| v.pop());
                    match next {
                        Some(n) if guard <= n_open => cur = n,
                        _ => {
                            return Err(Defect {
                                what: format!(
                                    "--cap: the open edges at {} do not form a closed outline",
                                    fmt3(self.vertices[cur as usize])
                                ),
                                fix: "repair the mesh in a mesh tool".into(),
                            })
                        }
                    }
                }
                loops.push(lp);
            }
        }
        let diag = self.diagonal();
        let mut worst = 0.0f64;
        let mut added = Vec::new();
        for lp in &loops {
            // The cap runs each open edge backwards.
            let poly: Vec<u32> = lp.iter().rev().copied().collect();
            let pts: Vec<[f64; 3]> = poly.iter().map(|&i| self.vertices[i as usize]).collect();
            let m = pts.len();
            let mut nrm = [0.0; 3];
            let mut centre = [0.0; 3];
            for i in 0..m {
                let (p, q) = (pts[i], pts[(i + 1) % m]);
                nrm[0] += (p[1] - q[1]) * (p[2] + q[2]);
                nrm[1] += (p[2] - q[2]) * (p[0] + q[0]);
                nrm[2] += (p[0] - q[0]) * (p[1] + q[1]);
                for k in 0..3 {
                    centre[k] += p[k] / m as f64;
                }
            }
            let len = norm(nrm);
            if m < 3 || len <= 1e-12 * diag * diag {
                return Err(Defect {
                    what: format!(
                        "--cap: the hole of {m} edges at {} encloses no area (a slit)",
                        fmt3(centre)
                    ),
                    fix: "repair the mesh in a mesh tool".into(),
                });
            }
            let nz = nrm.map(|x| x / len);
            for p in &pts {
                worst = worst.max(dot(sub(*p, centre), nz).abs());
            }
            // A basis (u, w) of the plane with u x w = n.
            let helper = if nz[0].abs() < 0.9 {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 1.0, 0.0]
            };
            let u = {
                let c = cross(helper, nz);
                let l = norm(c);
                c.map(|x| x / l)
            };
            let w = cross(nz, u);
            let flat: Vec<[f64; 2]> = pts
                .iter()
                .map(|p| {
                    let d = sub(*p, centre);
                    [dot(d, u), dot(d, w)]
                })
                .collect();
            let tris = ear_clip(&flat).ok_or_else(|| Defect {
                what: format!(
                    "--cap: could not triangulate the hole of {m} edges around {} (its outline is not a simple polygon in its plane)",
                    fmt3(centre)
                ),
                fix: "repair the mesh in a mesh tool".into(),
            })?;
            for [a, b, c] in tris {
                added.push([poly[a], poly[b], poly[c]]);
            }
        }
        self.triangles.extend(added);
        Ok((loops.len(), worst))
    }
}

/// What [`prepare`] does to a mesh, in this order: scale; drop collapsed
/// and duplicate triangles; mirror; orient consistently (`fix_normals`);
/// cap holes; turn closed components outward (`fix_normals`); rotate
/// (degrees about x, then y, then z, about the origin); translate.
#[derive(Clone, Debug, PartialEq)]
pub struct Prepare {
    pub scale: f64,
    pub mirror: Option<usize>,
    pub fix_normals: bool,
    pub cap: bool,
    pub rotate: [f64; 3],
    pub translate: [f64; 3],
}

impl Default for Prepare {
    fn default() -> Self {
        Prepare {
            scale: 1.0,
            mirror: None,
            fix_normals: false,
            cap: false,
            rotate: [0.0; 3],
            translate: [0.0; 3],
        }
    }
}

/// A mesh ready for the generator, its check and what was done to it.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub mesh: Mesh,
    pub check: Check,
    pub warnings: Vec<String>,
}

/// Applies [`Prepare`] and checks the result: a defect that stops the
/// generator (open, misoriented, non-manifold, inverted, empty) is an
/// error naming the option that fixes it.
pub fn prepare(mut mesh: Mesh, p: &Prepare) -> Result<Prepared, Defect> {
    if !(p.scale.is_finite() && p.scale > 0.0) {
        return Err(Defect {
            what: format!("--scale {} is not a positive number", p.scale),
            fix: "give a positive factor (0.001 for millimetres)".into(),
        });
    }
    if p.rotate.iter().chain(&p.translate).any(|x| !x.is_finite()) {
        return Err(Defect {
            what: "--rotate or --translate is not finite".into(),
            fix: "give finite numbers".into(),
        });
    }
    if p.scale != 1.0 {
        mesh.transform(p.scale, [0.0; 3], [0.0; 3]);
    }
    let mut warnings = mesh.clean();
    if mesh.triangles.is_empty() {
        return Err(Defect {
            what: "no triangles are left after dropping degenerate and duplicate ones".into(),
            fix: "check the file".into(),
        });
    }
    if let Some(a) = p.mirror {
        mesh.mirror(a)?;
        warnings.extend(mesh.clean());
    }
    if p.fix_normals {
        let n = mesh.orient()?;
        if n > 0 {
            warnings.push(format!(
                "--fix-normals: {n} triangles flipped to agree with their neighbours"
            ));
        }
    }
    if p.cap {
        let before = mesh.triangles.len();
        let (holes, dev) = mesh.cap()?;
        if holes > 0 {
            warnings.push(format!(
                "--cap: {holes} hole{} closed with {} triangles",
                if holes == 1 { "" } else { "s" },
                mesh.triangles.len() - before
            ));
        }
        if dev > 1e-6 * mesh.diagonal() {
            warnings.push(format!(
                "--cap: a hole's outline is not planar (it leaves its best-fit plane by up to {dev:.6} m): its cap is a triangulated surface spanning the outline"
            ));
        }
    }
    if p.fix_normals {
        let n = mesh.outward();
        if n > 0 {
            warnings.push(format!(
                "--fix-normals: {n} component{} turned outward (negative volume)",
                if n == 1 { "" } else { "s" }
            ));
        }
    }
    if p.rotate != [0.0; 3] || p.translate != [0.0; 3] {
        mesh.transform(1.0, p.rotate, p.translate);
    }
    if mesh.vertices.iter().flatten().any(|x| !x.is_finite()) {
        return Err(Defect {
            what: "coordinates overflow after --scale, --rotate or --translate".into(),
            fix: "give smaller factors".into(),
        });
    }
    let check = mesh.check();
    if let Some(d) = check.problem() {
        return Err(d);
    }
    Ok(Prepared {
        mesh,
        check,
        warnings,
    })
}

/// The sorted vertex triple and whether the triangle's order is an even
/// permutation of it.
fn canonical(t: [u32; 3]) -> ([u32; 3], bool) {
    let mut s = t;
    s.sort_unstable();
    let r = if t[0] == s[0] {
        t[1] == s[1]
    } else if t[1] == s[0] {
        t[2] == s[1]
    } else {
        t[0] == s[1]
    };
    (s, r)
}

fn cross2(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Triangulates a counter-clockwise simple polygon by ear clipping; None if
/// it finds no ear (not simple). Triangles are counter-clockwise. Only
/// non-convex vertices can block an ear, and the search resumes where the
/// last ear was cut: O(n^2) for the outlines of decks.
fn ear_clip(p: &[[f64; 2]]) -> Option<Vec<[usize; 3]>> {
    let n = p.len();
    if n < 3 {
        return None;
    }
    let scale = p
        .iter()
        .flat_map(|q| q.iter().map(|x| x.abs()))
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    let eps = 1e-14 * scale * scale;
    let mut prev: Vec<usize> = (0..n).map(|i| (i + n - 1) % n).collect();
    let mut next: Vec<usize> = (0..n).map(|i| (i + 1) % n).collect();
    let mut out = Vec::with_capacity(n - 2);
    let mut left = n;
    let mut i = 0;
    let mut fails = 0;
    while left > 3 {
        let (a, c) = (prev[i], next[i]);
        let mut ear = cross2(p[a], p[i], p[c]) > eps;
        if ear {
            let mut j = next[c];
            while j != a {
                let q = p[j];
                let reflex = cross2(p[prev[j]], q, p[next[j]]) <= eps;
                if reflex
                    && q != p[a]
                    && q != p[i]
                    && q != p[c]
                    && cross2(p[a], p[i], q) >= -eps
                    && cross2(p[i], p[c], q) >= -eps
                    && cross2(p[c], p[a], q) >= -eps
                {
                    ear = false;
                    break;
                }
                j = next[j];
            }
        }
        if ear {
            out.push([a, i, c]);
            next[a] = c;
            prev[c] = a;
            left -= 1;
            fails = 0;
            i = a;
        } else {
            i = next[i];
            fails += 1;
            if fails > left {
                return None;
            }
        }
    }
    let (a, c) = (prev[i], next[i]);
    if cross2(p[a], p[i], p[c]) <= eps {
        return None;
    }
    out.push([a, i, c]);
    Some(out)
}

/// An axis-aligned box, 12 triangles facing outward.
pub fn box_mesh(min: [f64; 3], max: [f64; 3]) -> Mesh {
    let v = |i: usize| {
        [
            if i & 1 == 0 { min[0] } else { max[0] },
            if i & 2 == 0 { min[1] } else { max[1] },
            if i & 4 == 0 { min[2] } else { max[2] },
        ]
    };
    Mesh {
        vertices: (0..8).map(v).collect(),
        triangles: vec![
            [0, 2, 1],
            [1, 2, 3], // z = min
            [4, 5, 6],
            [5, 7, 6], // z = max
            [0, 1, 4],
            [1, 5, 4], // y = min
            [2, 6, 3],
            [3, 6, 7], // y = max
            [0, 4, 2],
            [2, 4, 6], // x = min
            [1, 3, 5],
            [3, 7, 5], // x = max
        ],
    }
}

/// An icosphere of `levels` subdivisions (20 * 4^levels triangles) with
/// its vertices on the sphere, facing outward.
pub fn icosphere(centre: [f64; 3], radius: f64, levels: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let unit = |p: [f64; 3]| {
        let l = norm(p);
        p.map(|x| x / l)
    };
    for p in &mut v {
        *p = unit(*p);
    }
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<u64, u32> = HashMap::new();
        let mut nf = Vec::with_capacity(f.len() * 4);
        let mut m = |a: u32, b: u32, v: &mut Vec<[f64; 3]>| -> u32 {
            let key = edge_key(a, b).0;
            *mid.entry(key).or_insert_with(|| {
                let (p, q) = (v[a as usize], v[b as usize]);
                v.push(unit([p[0] + q[0], p[1] + q[1], p[2] + q[2]]));
                (v.len() - 1) as u32
            })
        };
        for &[a, b, c] in &f {
            let ab = m(a, b, &mut v);
            let bc = m(b, c, &mut v);
            let ca = m(c, a, &mut v);
            nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    Mesh {
        vertices: v
            .iter()
            .map(|p| {
                [
                    centre[0] + radius * p[0],
                    centre[1] + radius * p[1],
                    centre[2] + radius * p[2],
                ]
            })
            .collect(),
        triangles: f,
    }
}

/// Binary STL bytes of a mesh (f32 coordinates).
pub fn to_binary_stl(m: &Mesh) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out[..14].copy_from_slice(b"mps-gen binary");
    out.extend_from_slice(&(m.triangles.len() as u32).to_le_bytes());
    for t in 0..m.triangles.len() {
        let n = m.area_vector(t);
        let l = norm(n).max(f64::MIN_POSITIVE);
        for x in n {
            out.extend_from_slice(&((x / l) as f32).to_le_bytes());
        }
        for p in m.corners(t) {
            for x in p {
                out.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> Mesh {
        box_mesh([0.0, 0.0, 0.0], [1.0, 0.5, 0.25])
    }

    #[test]
    fn box_is_closed_oriented_with_exact_volume() {
        let c = unit_box().check();
        assert!(c.closed() && c.oriented(), "{}", c.report());
        assert_eq!(c.volume, 0.125);
        assert_eq!(c.area, 2.0 * (0.5 + 0.25 + 0.125));
        assert_eq!(c.components, 1);
        assert_eq!(c.problem(), None);
    }

    #[test]
    fn icosphere_volume_converges() {
        let m = icosphere([0.0; 3], 1.0, 4);
        let c = m.check();
        assert!(c.closed() && c.oriented() && c.problem().is_none());
        let exact = 4.0 / 3.0 * std::f64::consts::PI;
        assert!((c.volume / exact - 1.0).abs() < 0.005, "{}", c.volume);
        assert!(c.volume < exact);
    }

    #[test]
    fn binary_round_trip_and_lying_header() {
        let m = unit_box();
        let bytes = to_binary_stl(&m);
        let l = parse(&bytes).unwrap();
        assert_eq!(l.format, Format::Binary);
        assert_eq!(l.mesh.check().volume, 0.125);
        let mut lie = bytes.clone();
        lie[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = parse(&lie).unwrap_err();
        assert!(e.contains("header says 4294967295 triangles"), "{e}");
        let e = parse(&bytes[..bytes.len() - 7]).unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let mut zero = bytes[..84].to_vec();
        zero[80..84].copy_from_slice(&0u32.to_le_bytes());
        assert!(parse(&zero).unwrap_err().contains("no triangles"));
        let mut nan = bytes.clone();
        nan[84 + 12 + 4..84 + 12 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
        let e = parse(&nan).unwrap_err();
        assert!(e.contains("triangle 1") && e.contains("NaN"), "{e}");
        // A binary file whose header starts with "solid " is still binary.
        let mut solid = bytes.clone();
        solid[..6].copy_from_slice(b"solid ");
        assert_eq!(parse(&solid).unwrap().mesh.triangles.len(), 12);
    }

    fn ascii_of(m: &Mesh) -> String {
        let mut s = String::from("solid test\n");
        for t in 0..m.triangles.len() {
            s += "  facet normal 0 0 0\n    outer loop\n";
            for p in m.corners(t) {
                s += &format!("      vertex {} {} {}\n", p[0], p[1], p[2]);
            }
            s += "    endloop\n  endfacet\n";
        }
        s + "endsolid test\n"
    }

    #[test]
    fn ascii_reads_and_names_a_bad_number() {
        let text = ascii_of(&unit_box());
        let l = parse(text.as_bytes()).unwrap();
        assert_eq!(l.format, Format::Ascii);
        assert_eq!(l.mesh.check().volume, 0.125);
        // Third facet, second vertex.
        let bad = text.replacen("vertex 1 0.5 0", "vertex 1 0.5x 0", 1);
        let e = parse(bad.as_bytes()).unwrap_err();
        assert!(
            e.contains("bad number `0.5x`") && e.contains("facet"),
            "{e}"
        );
        let e = parse(b"solid x\nendsolid x\n").unwrap_err();
        assert!(e.contains("no triangles"), "{e}");
        let e = parse(
            text.replacen("vertex 0 0 0", "vertex 0 nan 0", 1)
                .as_bytes(),
        )
        .unwrap_err();
        assert!(e.contains("`nan`"), "{e}");
        // "solid" alone on the first line, no endsolid: read with a warning.
        let loose = text
            .replacen("solid test", "solid", 1)
            .replace("endsolid test\n", "");
        let l = parse(loose.as_bytes()).unwrap();
        assert_eq!(l.mesh.triangles.len(), 12);
        assert!(l.warnings.iter().any(|w| w.contains("endsolid")));
    }

    #[test]
    fn finds_open_flipped_and_duplicate_triangles() {
        let mut open = unit_box();
        open.triangles.truncate(10); // no x = max face
        let c = open.check();
        assert_eq!(c.open_edges, 4);
        assert_eq!(c.holes.len(), 1);
        assert_eq!(c.holes[0].plane, Some((0, 1.0)));
        assert!(c.problem().unwrap().fix.contains("--cap"));

        let mut flipped = unit_box();
        flipped.triangles[3].swap(1, 2);
        let c = flipped.check();
        assert_eq!(c.misoriented_edges, 3);
        assert!(c.problem().unwrap().fix.contains("--fix-normals"));
        assert_eq!(flipped.orient().unwrap(), 1);
        assert_eq!(flipped.check().problem(), None);

        let mut inverted = unit_box();
        inverted.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        let c = inverted.check();
        assert_eq!(c.volume, -0.125);
        assert!(c.problem().unwrap().what.contains("inverted"));
        assert_eq!(inverted.orient().unwrap(), 0);
        assert_eq!(inverted.outward(), 1);
        assert_eq!(inverted.check().volume, 0.125);

        let mut dup = unit_box();
        dup.triangles.push(dup.triangles[0]);
        dup.triangles.push([
            dup.triangles[1][1],
            dup.triangles[1][2],
            dup.triangles[1][0],
        ]);
        dup.triangles.push([0, 0, 1]);
        dup.triangles.push([4, 7, 6]); // and its opposite
        dup.triangles.push([4, 6, 7]);
        let c = dup.check();
        assert_eq!(
            (c.duplicates, c.opposite_duplicates, c.collapsed),
            (2, 1, 1)
        );
        let w = dup.clean();
        assert_eq!(w.len(), 3, "{w:?}");
        assert_eq!(dup.triangles.len(), 12);
        assert_eq!(dup.check().problem(), None);
    }

    #[test]
    fn caps_an_open_deck_and_mirrors_a_half_hull() {
        let full = box_mesh([0.0, -0.25, 0.0], [1.0, 0.25, 0.25]);
        let mut deck = full.clone();
        deck.triangles.remove(3);
        deck.triangles.remove(2); // z = max
        assert!(deck.check().problem().unwrap().fix.contains("--cap"));
        assert_eq!(deck.cap().unwrap(), (1, 0.0));
        let c = deck.check();
        assert_eq!((c.problem(), c.volume), (None, 0.125));

        // A half box y >= 0 with the y = 0 face missing, subdivided so that
        // the plane's edges are shared with the mirror image.
        let mut half = box_mesh([0.0, 0.0, 0.0], [1.0, 0.25, 0.25]);
        half.triangles.drain(4..6); // y = min
        let d = half.check().problem().unwrap();
        assert!(d.fix.contains("--mirror y"), "{d}");
        half.mirror(1).unwrap();
        let c = half.check();
        assert_eq!(c.problem(), None, "{}", c.report());
        assert_eq!(c.volume, 0.125);
        assert!(full.clone().mirror(1).is_err());
    }

    #[test]
    fn ear_clip_handles_concave_and_collinear_outlines() {
        // An L shape with a collinear vertex on its long side.
        let l = [
            [0.0, 0.0],
            [1.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ];
        let t = ear_clip(&l).unwrap();
        assert_eq!(t.len(), 5);
        let area: f64 = t
            .iter()
            .map(|&[a, b, c]| 0.5 * cross2(l[a], l[b], l[c]))
            .sum();
        assert!((area - 3.0).abs() < 1e-12);
        assert!(t.iter().all(|&[a, b, c]| cross2(l[a], l[b], l[c]) > 0.0));
        // A bow tie is not simple.
        assert!(ear_clip(&[[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]).is_none());
    }

    /// A small deterministic generator for the mutation tests.
    fn lcg(seed: &mut u64) -> usize {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 33) as usize
    }

    #[test]
    fn never_panics_on_mutated_files() {
        let good_bin = to_binary_stl(&icosphere([0.0; 3], 1.0, 1));
        let good_ascii = ascii_of(&unit_box()).into_bytes();
        let mut seed = 12345u64;
        let mut parsed = 0;
        for base in [&good_bin, &good_ascii] {
            for _ in 0..3000 {
                let mut b = base.clone();
                let k = lcg(&mut seed) % b.len();
                match lcg(&mut seed) % 4 {
                    0 => b.truncate(k),
                    1 => {
                        for _ in 0..1 + lcg(&mut seed) % 8 {
                            let k = lcg(&mut seed) % b.len();
                            b[k] = lcg(&mut seed) as u8;
                        }
                    }
                    2 => b.insert(k, lcg(&mut seed) as u8),
                    _ => {
                        b.remove(k);
                    }
                }
                if let Ok(l) = parse(&b) {
                    parsed += 1;
                    let _ = l.mesh.check().report();
                    let opts = Prepare {
                        cap: true,
                        fix_normals: true,
                        ..Default::default()
                    };
                    let _ = prepare(l.mesh.clone(), &opts);
                    let _ = prepare(
                        l.mesh,
                        &Prepare {
                            mirror: Some(1),
                            ..Default::default()
                        },
                    );
                }
            }
        }
        assert!(parsed > 100, "{parsed}");
    }
}
