//! The particle-set file (DESIGN.md Section 1), version 1: what mps-gen
//! writes and mps-fem and beam-props read. A VTK XML UnstructuredGrid
//! (`.vtu`) that ParaView opens as it is:
//!
//! - one `VTK_VERTEX` cell per point; `Points` Float64 x3 (m);
//! - point arrays `kind` (UInt8: 0 fluid, 1 wall, 2 dummy, 3 interior,
//!   see [`kind`]), `normal` (Float64 x3: the outward unit normal of the
//!   nearest body or wall surface, zero for fluid), `body` (UInt32: which
//!   structure a particle belongs to) and, optionally, `section` (Int32:
//!   the beam node group) and `area` (Float64 x3: the outward area vector
//!   of the body surface a wall particle stands for, m^2, its share of the
//!   mesh's triangles; zero for the other kinds; mps-fem's Eq. 24 takes it
//!   in place of dp^2 along the normal);
//! - a `<FieldData>` (under `<UnstructuredGrid>`) with `dp` (Float64, one
//!   value: the lattice spacing, m) and `particle_set_version` (Int32 = 1).
//!
//! Arrays are written inline, base64 binary with a UInt64 byte-count header
//! (as [`crate::vtk`] writes them) or ASCII. The reader takes both (and a
//! UInt32 header, and Float32 or any integer type where the values fit), and
//! refuses appended or compressed data, big-endian files, several pieces,
//! missing arrays, wrong lengths, non-finite values and unknown kinds with a
//! message saying what is wrong. It never allocates in proportion to a
//! claimed size: counts in the file are compared with the data that is
//! actually there.

use crate::vtk::base64;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// The version this module writes and reads.
pub const VERSION: i32 = 1;

/// The values of the `kind` array.
pub mod kind {
    pub const FLUID: u8 = 0;
    pub const WALL: u8 = 1;
    pub const DUMMY: u8 = 2;
    /// The inside of a body below its dummy layers (`mps-gen --fill`).
    pub const INTERIOR: u8 = 3;
    /// Names, indexed by kind.
    pub const NAMES: [&str; 4] = ["fluid", "wall", "dummy", "interior"];
}

/// A set of particles on a lattice of spacing `dp`. All vectors have one
/// entry per particle (`section`, when present, too).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleSet {
    /// Lattice spacing (m).
    pub dp: f64,
    pub pos: Vec<[f64; 3]>,
    /// 0 fluid, 1 wall, 2 dummy, 3 interior (see [`kind`]).
    pub kind: Vec<u8>,
    /// Outward unit normal of the nearest surface; zero for fluid.
    pub normal: Vec<[f64; 3]>,
    pub body: Vec<u32>,
    /// Beam node group of each particle, if assigned.
    pub section: Option<Vec<i32>>,
    /// The outward area vector (m^2) of the surface each wall particle
    /// stands for, if measured.
    pub area: Option<Vec<[f64; 3]>>,
}

impl ParticleSet {
    /// An empty set of spacing `dp`.
    pub fn new(dp: f64) -> Self {
        ParticleSet {
            dp,
            ..Default::default()
        }
    }

    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Appends one particle (no section).
    pub fn push(&mut self, pos: [f64; 3], kind: u8, normal: [f64; 3], body: u32) {
        self.pos.push(pos);
        self.kind.push(kind);
        self.normal.push(normal);
        self.body.push(body);
    }

    /// The particles at `keep` (indices, in that order), every array with
    /// them.
    pub fn select(&self, keep: &[usize]) -> ParticleSet {
        let pick = |v: &[[f64; 3]]| keep.iter().map(|&i| v[i]).collect();
        ParticleSet {
            dp: self.dp,
            pos: pick(&self.pos),
            kind: keep.iter().map(|&i| self.kind[i]).collect(),
            normal: pick(&self.normal),
            body: keep.iter().map(|&i| self.body[i]).collect(),
            section: self
                .section
                .as_ref()
                .map(|s| keep.iter().map(|&i| s[i]).collect()),
            area: self.area.as_deref().map(pick),
        }
    }

    /// Particles of each kind: `[fluid, wall, dummy, interior]`.
    pub fn count_by_kind(&self) -> [usize; 4] {
        let mut c = [0usize; 4];
        for &k in &self.kind {
            if let Some(x) = c.get_mut(k as usize) {
                *x += 1;
            }
        }
        c
    }

    /// Checks lengths, finiteness, kinds and dp.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.pos.len();
        if !(self.dp.is_finite() && self.dp > 0.0) {
            return Err(format!("dp = {} is not a positive spacing", self.dp));
        }
        for (name, len) in [
            ("kind", self.kind.len()),
            ("normal", self.normal.len()),
            ("body", self.body.len()),
        ] {
            if len != n {
                return Err(format!("`{name}` has {len} entries for {n} points"));
            }
        }
        if let Some(s) = &self.section {
            if s.len() != n {
                return Err(format!("`section` has {} entries for {n} points", s.len()));
            }
        }
        if let Some(a) = &self.area {
            if a.len() != n {
                return Err(format!("`area` has {} entries for {n} points", a.len()));
            }
            if let Some(i) = a.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
                return Err(format!("the area vector of point {i} is not finite"));
            }
        }
        if let Some(i) = self
            .pos
            .iter()
            .position(|p| p.iter().any(|x| !x.is_finite()))
        {
            return Err(format!("point {i} has a non-finite coordinate"));
        }
        if let Some(i) = self
            .normal
            .iter()
            .position(|p| p.iter().any(|x| !x.is_finite()))
        {
            return Err(format!("the normal of point {i} is not finite"));
        }
        if let Some(i) = self.kind.iter().position(|&k| k > kind::INTERIOR) {
            return Err(format!(
                "point {i} has kind {}; kinds are 0 fluid, 1 wall, 2 dummy, 3 interior",
                self.kind[i]
            ));
        }
        Ok(())
    }

    /// The `.vtu` text (base64 binary arrays, or ASCII).
    pub fn write_vtu(&self, ascii: bool) -> String {
        let n = self.pos.len();
        let mut s = String::with_capacity(64 + n * if ascii { 120 } else { 80 });
        s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n    <FieldData>\n");
        let _ = writeln!(
            s,
            "      <DataArray type=\"Float64\" Name=\"dp\" NumberOfTuples=\"1\" format=\"ascii\">{}</DataArray>",
            self.dp
        );
        let _ = writeln!(
            s,
            "      <DataArray type=\"Int32\" Name=\"particle_set_version\" NumberOfTuples=\"1\" format=\"ascii\">{VERSION}</DataArray>"
        );
        s.push_str("    </FieldData>\n");
        let _ = writeln!(
            s,
            "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n      <PointData Scalars=\"kind\" Vectors=\"normal\">"
        );
        array(&mut s, "kind", 1, Data::U8(&self.kind), ascii);
        array(
            &mut s,
            "normal",
            3,
            Data::F64(self.normal.as_flattened()),
            ascii,
        );
        array(&mut s, "body", 1, Data::U32(&self.body), ascii);
        if let Some(sec) = &self.section {
            array(&mut s, "section", 1, Data::I32(sec), ascii);
        }
        if let Some(a) = &self.area {
            array(&mut s, "area", 3, Data::F64(a.as_flattened()), ascii);
        }
        s.push_str("      </PointData>\n      <Points>\n");
        array(
            &mut s,
            "Points",
            3,
            Data::F64(self.pos.as_flattened()),
            ascii,
        );
        s.push_str("      </Points>\n      <Cells>\n");
        let ids: Vec<i64> = (0..n as i64).collect();
        let offs: Vec<i64> = (1..=n as i64).collect();
        array(&mut s, "connectivity", 1, Data::I64(&ids), ascii);
        array(&mut s, "offsets", 1, Data::I64(&offs), ascii);
        array(&mut s, "types", 1, Data::U8(&vec![1u8; n]), ascii);
        s.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
        s
    }

    /// Writes the set to a file (atomically: write then rename) or, for
    /// `-`, to stdout.
    pub fn write_path<P: AsRef<Path>>(&self, path: P, ascii: bool) -> std::io::Result<()> {
        let path = path.as_ref();
        let text = self.write_vtu(ascii);
        if path.as_os_str() == "-" {
            let mut out = std::io::stdout().lock();
            out.write_all(text.as_bytes())?;
            out.flush()
        } else {
            crate::frame::write_atomic(path, text.as_bytes())
        }
    }

    /// Reads a particle set from `.vtu` text. The message says what is
    /// wrong (not which file: see [`ParticleSet::read_path`]).
    pub fn read_vtu(text: &str) -> Result<ParticleSet, String> {
        let doc = parse_xml(text)?;
        read_doc(&doc)
    }

    /// Reads a particle set from a file, or from stdin for `-`. Messages
    /// start with the file's name.
    pub fn read_path<P: AsRef<Path>>(path: P) -> Result<ParticleSet, String> {
        let path = path.as_ref();
        let (shown, bytes) = crate::frame::read_input(path)?;
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            format!(
                "{shown}: not a particle set: not UTF-8 text (a .vtu is XML) at byte {}",
                e.valid_up_to()
            )
        })?;
        Self::read_vtu(text).map_err(|e| format!("{shown}: {e}"))
    }
}

// ---------------------------------------------------------------- writing

enum Data<'a> {
    F64(&'a [f64]),
    U8(&'a [u8]),
    U32(&'a [u32]),
    I32(&'a [i32]),
    I64(&'a [i64]),
}

fn join<T: std::fmt::Display>(v: &[T]) -> String {
    let mut s = String::with_capacity(v.len() * 8);
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        let _ = write!(s, "{x}");
    }
    s
}

fn array(out: &mut String, name: &str, components: usize, d: Data, ascii: bool) {
    let (ty, bytes, text): (&str, Vec<u8>, String) = match d {
        Data::F64(x) if ascii => ("Float64", vec![], join(x)),
        Data::F64(x) => (
            "Float64",
            x.iter().flat_map(|v| v.to_le_bytes()).collect(),
            String::new(),
        ),
        Data::U8(x) if ascii => ("UInt8", vec![], join(x)),
        Data::U8(x) => ("UInt8", x.to_vec(), String::new()),
        Data::U32(x) if ascii => ("UInt32", vec![], join(x)),
        Data::U32(x) => (
            "UInt32",
            x.iter().flat_map(|v| v.to_le_bytes()).collect(),
            String::new(),
        ),
        Data::I32(x) if ascii => ("Int32", vec![], join(x)),
        Data::I32(x) => (
            "Int32",
            x.iter().flat_map(|v| v.to_le_bytes()).collect(),
            String::new(),
        ),
        Data::I64(x) if ascii => ("Int64", vec![], join(x)),
        Data::I64(x) => (
            "Int64",
            x.iter().flat_map(|v| v.to_le_bytes()).collect(),
            String::new(),
        ),
    };
    let _ = writeln!(
        out,
        "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"{}\">",
        if ascii { "ascii" } else { "binary" }
    );
    if ascii {
        out.push_str(&text);
    } else {
        let mut buf = (bytes.len() as u64).to_le_bytes().to_vec();
        buf.extend_from_slice(&bytes);
        out.push_str(&base64(&buf));
    }
    out.push_str("\n        </DataArray>\n");
}

// ------------------------------------------------------------ a small XML

/// An XML element: name, attributes, children and its text pieces.
struct Element<'a> {
    name: &'a str,
    attrs: Vec<(&'a str, String)>,
    children: Vec<Element<'a>>,
    text: Vec<&'a str>,
    /// Byte offset of the start tag, for messages.
    at: usize,
}

impl<'a> Element<'a> {
    fn attr(&self, key: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| v.as_str())
    }

    fn children_named<'s>(&'s self, name: &'s str) -> impl Iterator<Item = &'s Element<'a>> + 's {
        self.children.iter().filter(move |c| c.name == name)
    }
}

fn line_of(text: &str, at: usize) -> usize {
    text.as_bytes()[..at.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

fn unescape(v: &str) -> String {
    if !v.contains('&') {
        return v.to_string();
    }
    v.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// Parses the document; returns its root element. Handles declarations,
/// comments, CDATA, attributes in either quote and self-closing tags;
/// nesting deeper than 64 is refused.
fn parse_xml(text: &str) -> Result<Element<'_>, String> {
    let b = text.as_bytes();
    let err = |at: usize, what: &str| {
        format!("not well-formed XML at line {}: {what}", line_of(text, at))
    };
    let mut stack: Vec<Element> = Vec::new();
    let mut root: Option<Element> = None;
    let mut i = 0usize;
    while i < b.len() {
        if b[i] != b'<' {
            let end = text[i..].find('<').map_or(b.len(), |k| i + k);
            let piece = &text[i..end];
            if let Some(top) = stack.last_mut() {
                top.text.push(piece);
            } else if !piece.trim().is_empty() {
                return Err(err(i, "text outside the root element"));
            }
            i = end;
            continue;
        }
        let rest = &text[i..];
        if rest.starts_with("<?") {
            let k = rest
                .find("?>")
                .ok_or_else(|| err(i, "unterminated <?...?>"))?;
            i += k + 2;
        } else if rest.starts_with("<!--") {
            let k = rest
                .find("-->")
                .ok_or_else(|| err(i, "unterminated comment"))?;
            i += k + 3;
        } else if rest.starts_with("<![CDATA[") {
            let k = rest
                .find("]]>")
                .ok_or_else(|| err(i, "unterminated CDATA"))?;
            let top = stack
                .last_mut()
                .ok_or_else(|| err(i, "CDATA outside the root element"))?;
            top.text.push(&rest[9..k]);
            i += k + 3;
        } else if rest.starts_with("<!") {
            let k = rest
                .find('>')
                .ok_or_else(|| err(i, "unterminated <!...>"))?;
            i += k + 1;
        } else if let Some(r) = rest.strip_prefix("</") {
            let k = r.find('>').ok_or_else(|| err(i, "unterminated end tag"))?;
            let name = r[..k].trim();
            let el = stack
                .pop()
                .ok_or_else(|| err(i, &format!("</{name}> closes nothing")))?;
            if el.name != name {
                return Err(err(i, &format!("</{name}> closes <{}>", el.name)));
            }
            i += 2 + k + 1;
            match stack.last_mut() {
                Some(parent) => parent.children.push(el),
                None => {
                    if root.is_some() {
                        return Err(err(el.at, "a second root element"));
                    }
                    root = Some(el);
                }
            }
        } else {
            // A start tag: name, attributes, `>` or `/>`.
            let start = i;
            i += 1;
            let name_end = text[i..]
                .find(|c: char| c.is_whitespace() || c == '>' || c == '/')
                .map_or(b.len(), |k| i + k);
            let name = &text[i..name_end];
            if name.is_empty() {
                return Err(err(start, "a tag without a name"));
            }
            i = name_end;
            let mut attrs = Vec::new();
            let closed;
            loop {
                while i < b.len() && b[i].is_ascii_whitespace() {
                    i += 1;
                }
                if i >= b.len() {
                    return Err(err(start, &format!("unterminated <{name}>")));
                }
                if b[i] == b'>' {
                    i += 1;
                    closed = false;
                    break;
                }
                if text[i..].starts_with("/>") {
                    i += 2;
                    closed = true;
                    break;
                }
                let eq = text[i..]
                    .find('=')
                    .map(|k| i + k)
                    .ok_or_else(|| err(i, "an attribute without a value"))?;
                let key = text[i..eq].trim();
                if key.is_empty()
                    || key.contains(|c: char| c.is_whitespace() || c == '>' || c == '<')
                {
                    return Err(err(i, &format!("a malformed attribute in <{name}>")));
                }
                let mut j = eq + 1;
                while j < b.len() && b[j].is_ascii_whitespace() {
                    j += 1;
                }
                let q = *b.get(j).ok_or_else(|| err(j, "unterminated attribute"))?;
                if q != b'"' && q != b'\'' {
                    return Err(err(j, &format!("attribute `{key}` is not quoted")));
                }
                let close = text[j + 1..]
                    .find(q as char)
                    .map(|k| j + 1 + k)
                    .ok_or_else(|| err(j, &format!("unterminated value of attribute `{key}`")))?;
                attrs.push((key, unescape(&text[j + 1..close])));
                i = close + 1;
            }
            let el = Element {
                name,
                attrs,
                children: Vec::new(),
                text: Vec::new(),
                at: start,
            };
            if closed {
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None => {
                        if root.is_some() {
                            return Err(err(start, "a second root element"));
                        }
                        root = Some(el);
                    }
                }
            } else {
                if stack.len() >= 64 {
                    return Err(err(start, "elements nested deeper than 64"));
                }
                if root.is_some() && stack.is_empty() {
                    return Err(err(start, "a second root element"));
                }
                stack.push(el);
            }
        }
    }
    if let Some(open) = stack.last() {
        return Err(err(
            open.at,
            &format!("<{}> is never closed (file truncated?)", open.name),
        ));
    }
    root.ok_or_else(|| "not a particle set: no XML element (empty file?)".to_string())
}

// ------------------------------------------------------------ data arrays

fn b64_value(c: u8) -> Option<u32> {
    Some(match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => return None,
    } as u32)
}

/// Decodes base64, ignoring whitespace; padding may end a block in the
/// middle (VTK may encode header and data as two blocks).
pub(crate) fn decode_base64(pieces: &[&str]) -> Result<Vec<u8>, String> {
    let len: usize = pieces.iter().map(|p| p.len()).sum();
    let mut out = Vec::with_capacity(len / 4 * 3 + 3);
    let mut quad = [0u8; 4];
    let mut q = 0usize;
    let flush = |quad: &[u8; 4], q: usize, out: &mut Vec<u8>| -> Result<(), String> {
        let pad = quad[..q].iter().filter(|&&c| c == b'=').count();
        let data = q - pad;
        if quad[..data].contains(&b'=') || data < 2 {
            return Err("malformed base64 padding".into());
        }
        let mut n = 0u32;
        for (k, &c) in quad[..data].iter().enumerate() {
            let v =
                b64_value(c).ok_or_else(|| format!("invalid base64 character {:?}", c as char))?;
            n |= v << (18 - 6 * k);
        }
        let bytes = n.to_be_bytes();
        out.extend_from_slice(&bytes[1..data]);
        Ok(())
    };
    for p in pieces {
        for &c in p.as_bytes() {
            if c.is_ascii_whitespace() {
                continue;
            }
            if c != b'=' && b64_value(c).is_none() {
                return Err(format!("invalid base64 character {:?}", c as char));
            }
            quad[q] = c;
            q += 1;
            if q == 4 {
                flush(&quad, 4, &mut out)?;
                q = 0;
            }
        }
    }
    if q > 0 {
        flush(&quad, q, &mut out)?;
    }
    Ok(out)
}

/// VTK scalar types: (size in bytes, is integer).
fn type_info(ty: &str) -> Option<(usize, bool)> {
    Some(match ty {
        "Int8" | "UInt8" => (1, true),
        "Int16" | "UInt16" => (2, true),
        "Int32" | "UInt32" => (4, true),
        "Int64" | "UInt64" => (8, true),
        "Float32" => (4, false),
        "Float64" => (8, false),
        _ => return None,
    })
}

fn le_value(ty: &str, c: &[u8]) -> f64 {
    let mut b8 = [0u8; 8];
    b8[..c.len()].copy_from_slice(c);
    match ty {
        "Int8" => c[0] as i8 as f64,
        "UInt8" => c[0] as f64,
        "Int16" => i16::from_le_bytes([c[0], c[1]]) as f64,
        "UInt16" => u16::from_le_bytes([c[0], c[1]]) as f64,
        "Int32" => i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
        "UInt32" => u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
        "Int64" => i64::from_le_bytes(b8) as f64,
        "UInt64" => u64::from_le_bytes(b8) as f64,
        "Float32" => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
        _ => f64::from_le_bytes(b8),
    }
}

/// A decoded array: its values (as f64; integers up to 2^53 exactly),
/// components and whether its type is an integer type.
struct Array {
    values: Vec<f64>,
    components: usize,
    integer: bool,
}

struct Format {
    header_u64: bool,
}

fn decode_array(el: &Element, what: &str, fmt: &Format) -> Result<Array, String> {
    let ty = el
        .attr("type")
        .ok_or_else(|| format!("{what}: no `type` attribute"))?;
    let (size, integer) = type_info(ty).ok_or_else(|| {
        format!(
            "{what}: unsupported type `{ty}` (expected a VTK scalar type such as Float64 or UInt8)"
        )
    })?;
    let components = match el.attr("NumberOfComponents") {
        None => 1,
        Some(v) => v
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&c| (1..=64).contains(&c))
            .ok_or_else(|| {
                format!("{what}: NumberOfComponents=\"{v}\" is not a number from 1 to 64")
            })?,
    };
    let format = el.attr("format").unwrap_or("ascii");
    let values = match format {
        "ascii" => {
            let mut v = Vec::new();
            for piece in &el.text {
                for tok in piece.split_ascii_whitespace() {
                    let x: f64 = tok
                        .parse()
                        .map_err(|_| format!("{what}: `{}` is not a number", tok.chars().take(40).collect::<String>()))?;
                    v.push(x);
                }
            }
            v
        }
        "binary" => {
            let bytes = decode_base64(&el.text).map_err(|e| format!("{what}: {e}"))?;
            let h = if fmt.header_u64 { 8 } else { 4 };
            if bytes.len() < h {
                return Err(format!("{what}: binary data shorter than its {h}-byte header"));
            }
            let mut hb = [0u8; 8];
            hb[..h].copy_from_slice(&bytes[..h]);
            let claimed = u64::from_le_bytes(hb);
            let have = (bytes.len() - h) as u64;
            if claimed > have {
                return Err(format!(
                    "{what}: the header claims {claimed} bytes of data but only {have} follow (truncated?)"
                ));
            }
            if claimed % size as u64 != 0 {
                return Err(format!("{what}: {claimed} bytes is not a whole number of {ty} values"));
            }
            bytes[h..h + claimed as usize].chunks_exact(size).map(|c| le_value(ty, c)).collect()
        }
        "appended" => {
            return Err(format!(
                "{what}: appended data is not supported; save the file with inline binary (base64) or ascii arrays"
            ))
        }
        other => return Err(format!("{what}: unknown format=\"{other}\" (expected ascii or binary)")),
    };
    Ok(Array {
        values,
        components,
        integer,
    })
}

fn read_doc(root: &Element) -> Result<ParticleSet, String> {
    if root.name != "VTKFile" {
        return Err(format!(
            "not a particle set: the root element is <{}>, not <VTKFile>",
            root.name
        ));
    }
    match root.attr("type") {
        Some("UnstructuredGrid") => {}
        Some(t) => {
            return Err(format!(
                "not a particle set: VTKFile type=\"{t}\", expected UnstructuredGrid"
            ))
        }
        None => return Err("not a particle set: VTKFile has no type attribute".into()),
    }
    if let Some(bo) = root.attr("byte_order") {
        if bo != "LittleEndian" {
            return Err(format!(
                "byte_order=\"{bo}\" is not supported (only LittleEndian)"
            ));
        }
    }
    if let Some(c) = root.attr("compressor") {
        return Err(format!(
            "compressed arrays ({c}) are not supported; save the file uncompressed"
        ));
    }
    let header_u64 = match root.attr("header_type") {
        None | Some("UInt32") => false,
        Some("UInt64") => true,
        Some(h) => {
            return Err(format!(
                "header_type=\"{h}\" is not supported (UInt64 or UInt32)"
            ))
        }
    };
    let fmt = Format { header_u64 };
    let grids: Vec<&Element> = root.children_named("UnstructuredGrid").collect();
    let grid = match grids.as_slice() {
        [g] => *g,
        [] => return Err("not a particle set: no <UnstructuredGrid>".into()),
        _ => return Err("more than one <UnstructuredGrid>".into()),
    };
    let pieces: Vec<&Element> = grid.children_named("Piece").collect();
    let piece = match pieces.as_slice() {
        [p] => *p,
        [] => return Err("no <Piece> in the <UnstructuredGrid>".into()),
        _ => {
            return Err(format!(
                "{} pieces: a particle set has exactly one <Piece>",
                pieces.len()
            ))
        }
    };
    let n_attr = piece
        .attr("NumberOfPoints")
        .ok_or("<Piece> has no NumberOfPoints")?;
    let n: usize = n_attr
        .trim()
        .parse()
        .map_err(|_| format!("NumberOfPoints=\"{n_attr}\" is not a count"))?;

    // FieldData: under the grid (as VTK writes it) or the piece.
    let mut dp = None;
    let mut version = None;
    for fd in grid
        .children_named("FieldData")
        .chain(piece.children_named("FieldData"))
    {
        for a in fd.children_named("DataArray") {
            let name = a.attr("Name").unwrap_or("");
            if name != "dp" && name != "particle_set_version" {
                continue;
            }
            let what = format!("field `{name}`");
            let arr = decode_array(a, &what, &fmt)?;
            if arr.values.len() != 1 {
                return Err(format!("{what}: {} values, expected 1", arr.values.len()));
            }
            if name == "dp" {
                dp = Some(arr.values[0]);
            } else {
                version = Some(arr.values[0]);
            }
        }
    }
    let version = version.ok_or("not a particle set: no `particle_set_version` in <FieldData>")?;
    if version != VERSION as f64 {
        return Err(format!(
            "particle_set_version {version}: this program reads version {VERSION}"
        ));
    }
    let dp = dp.ok_or("no `dp` in <FieldData>")?;
    if !(dp.is_finite() && dp > 0.0) {
        return Err(format!("field `dp` = {dp} is not a positive spacing"));
    }

    let get = |parent: Option<&Element>, name: &str, what: &str| -> Result<Option<Array>, String> {
        let Some(parent) = parent else {
            return Ok(None);
        };
        let mut found = parent
            .children_named("DataArray")
            .filter(|a| a.attr("Name") == Some(name));
        let Some(el) = found.next() else {
            return Ok(None);
        };
        if found.next().is_some() {
            return Err(format!("two {what} arrays"));
        }
        decode_array(el, what, &fmt).map(Some)
    };
    let check_len = |a: &Array, what: &str, comps: usize| -> Result<(), String> {
        if a.components != comps {
            return Err(format!(
                "{what}: {} components, expected {comps}",
                a.components
            ));
        }
        let want = n
            .checked_mul(comps)
            .ok_or_else(|| format!("NumberOfPoints={n} is too large"))?;
        if a.values.len() != want {
            return Err(format!(
                "{what}: {} values, expected {want} ({n} points x {comps})",
                a.values.len()
            ));
        }
        Ok(())
    };
    let points_el = piece.children_named("Points").next();
    let points = get(points_el, "Points", "<Points>")?
        .or(match points_el {
            // The Points array need not be named.
            Some(p) => match p.children_named("DataArray").next() {
                Some(el) => Some(decode_array(el, "<Points>", &fmt)?),
                None => None,
            },
            None => None,
        })
        .ok_or("no <Points> array")?;
    check_len(&points, "<Points>", 3)?;
    if points.integer {
        return Err("<Points>: integer coordinates; expected Float64 or Float32".into());
    }
    let pd = piece.children_named("PointData").next();
    let need = |name: &str| -> Result<Array, String> {
        get(pd, name, &format!("point array `{name}`"))?
            .ok_or_else(|| format!("not a particle set: no point array `{name}`"))
    };
    let kind_a = need("kind")?;
    check_len(&kind_a, "point array `kind`", 1)?;
    let normal_a = need("normal")?;
    check_len(&normal_a, "point array `normal`", 3)?;
    let body_a = need("body")?;
    check_len(&body_a, "point array `body`", 1)?;
    let section_a = get(pd, "section", "point array `section`")?;
    if let Some(s) = &section_a {
        check_len(s, "point array `section`", 1)?;
    }
    let area_a = get(pd, "area", "point array `area`")?;
    if let Some(a) = &area_a {
        check_len(a, "point array `area`", 3)?;
    }
    let int_of = |a: &Array, what: &str, lo: f64, hi: f64| -> Result<Vec<f64>, String> {
        if !a.integer {
            return Err(format!("{what}: type is not an integer type"));
        }
        if let Some(i) = a.values.iter().position(|&v| !(v >= lo && v <= hi)) {
            return Err(format!(
                "{what}: value {} at point {i} is outside [{lo}, {hi}]",
                a.values[i]
            ));
        }
        Ok(a.values.clone())
    };
    let kind: Vec<u8> = int_of(&kind_a, "point array `kind`", 0.0, kind::INTERIOR as f64)?
        .into_iter()
        .map(|v| v as u8)
        .collect();
    let body: Vec<u32> = int_of(&body_a, "point array `body`", 0.0, u32::MAX as f64)?
        .into_iter()
        .map(|v| v as u32)
        .collect();
    let section = match &section_a {
        Some(s) => Some(
            int_of(s, "point array `section`", i32::MIN as f64, i32::MAX as f64)?
                .into_iter()
                .map(|v| v as i32)
                .collect(),
        ),
        None => None,
    };
    if normal_a.integer {
        return Err("point array `normal`: integer type; expected Float64 or Float32".into());
    }
    let triples =
        |v: &[f64]| -> Vec<[f64; 3]> { v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect() };
    let set = ParticleSet {
        dp,
        pos: triples(&points.values),
        kind,
        normal: triples(&normal_a.values),
        body,
        section,
        area: area_a.map(|a| triples(&a.values)),
    };
    set.validate()?;
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(section: bool) -> ParticleSet {
        let mut s = ParticleSet::new(0.025);
        s.push([0.0125, -0.1, 1.0 / 3.0], kind::WALL, [0.0, 0.0, 1.0], 0);
        s.push([1e-300, 2.5e10, -0.0], kind::DUMMY, [0.6, 0.8, 0.0], 7);
        s.push([0.3, 0.2, 0.1], kind::INTERIOR, [-1.0, 0.0, 0.0], u32::MAX);
        s.push([5.0, 6.0, 7.0], kind::FLUID, [0.0; 3], 0);
        if section {
            s.section = Some(vec![0, 1, -1, i32::MAX]);
            s.area = Some(vec![
                [0.0, 0.0, 6.25e-4],
                [0.0; 3],
                [0.0; 3],
                [1.0 / 3.0, -0.0, 1e-300],
            ]);
        }
        s
    }

    #[test]
    fn round_trips_binary_and_ascii() {
        for section in [false, true] {
            let s = sample(section);
            for ascii in [false, true] {
                let text = s.write_vtu(ascii);
                let r =
                    ParticleSet::read_vtu(&text).unwrap_or_else(|e| panic!("ascii={ascii}: {e}"));
                assert_eq!(r, s, "ascii={ascii} section={section}");
                assert_eq!(
                    r.pos[1][2].to_bits(),
                    (-0.0f64).to_bits(),
                    "bit-exact, signed zero kept"
                );
            }
        }
        assert_eq!(sample(false).count_by_kind(), [1, 1, 1, 1]);
    }

    #[test]
    fn empty_set_round_trips() {
        let s = ParticleSet::new(0.5);
        assert_eq!(ParticleSet::read_vtu(&s.write_vtu(false)).unwrap(), s);
    }

    #[test]
    fn reads_split_base64_blocks_and_uint32_headers() {
        // Header and data encoded as two base64 blocks, UInt32 header: as
        // VTK itself may write them.
        let s = sample(false);
        let text = s
            .write_vtu(false)
            .replace("header_type=\"UInt64\"", "header_type=\"UInt32\"");
        // Re-encode every binary array with a 4-byte header in its own block.
        let mut out = String::new();
        let mut rest = text.as_str();
        while let Some(k) = rest.find("format=\"binary\">\n") {
            let head = k + "format=\"binary\">\n".len();
            out.push_str(&rest[..head]);
            let end = rest[head..].find('\n').unwrap() + head;
            let bytes = decode_base64(&[&rest[head..end]]).unwrap();
            let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as u32;
            out.push_str(&base64(&n.to_le_bytes()));
            out.push_str(&base64(&bytes[8..]));
            rest = &rest[end..];
        }
        out.push_str(rest);
        assert_eq!(ParticleSet::read_vtu(&out).unwrap(), s);
    }

    fn refused(text: &str, needle: &str) {
        match ParticleSet::read_vtu(text) {
            Ok(_) => panic!("accepted; expected a refusal mentioning {needle:?}"),
            Err(e) => assert!(e.contains(needle), "message {e:?} lacks {needle:?}"),
        }
    }

    #[test]
    fn refuses_what_it_cannot_read() {
        let good = sample(false).write_vtu(false);
        let ascii = sample(false).write_vtu(true);
        refused("", "no XML element");
        refused(
            "<VTKFile type=\"PolyData\"></VTKFile>",
            "expected UnstructuredGrid",
        );
        refused(&good[..good.find("</PointData>").unwrap()], "never closed");
        for cut in (0..good.len()).step_by(97) {
            assert!(ParticleSet::read_vtu(&good[..cut]).is_err(), "cut at {cut}");
        }
        refused(
            &good.replace("particle_set_version", "version_x"),
            "particle_set_version",
        );
        refused(
            &good.replace(">1</DataArray>", ">2</DataArray>"),
            "reads version 1",
        );
        refused(
            &good.replace("Name=\"kind\"", "Name=\"kinds\""),
            "no point array `kind`",
        );
        refused(
            &good.replace("NumberOfPoints=\"4\"", "NumberOfPoints=\"5\""),
            "expected 15",
        );
        refused(
            &good.replace("NumberOfPoints=\"4\"", "NumberOfPoints=\"99999999999999\""),
            "values, expected",
        );
        refused(
            &good.replace("format=\"binary\"", "format=\"appended\""),
            "appended",
        );
        refused(
            &good.replace(
                "header_type=\"UInt64\"",
                "header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\"",
            ),
            "compressed",
        );
        refused(&good.replace("LittleEndian", "BigEndian"), "BigEndian");
        refused(&ascii.replace("0.0125", "0.0125x"), "is not a number");
        refused(&ascii.replace("0.0125", "nan"), "non-finite");
        refused(&ascii.replace("1 2 3 0", "1 2 9 0"), "outside [0, 3]");
        refused(&good.replace("<Piece", "<Piece/><Piece"), "pieces");
        // A binary array whose header claims more bytes than follow.
        let mut lie = (1u64 << 40).to_le_bytes().to_vec();
        lie.extend_from_slice(&[1, 1, 1, 1]);
        let k = good.find("Name=\"kind\"").unwrap();
        let start = good[k..].find('\n').unwrap() + k + 1;
        let end = good[start..].find('\n').unwrap() + start;
        let bad = format!("{}{}{}", &good[..start], base64(&lie), &good[end..]);
        refused(&bad, "claims 1099511627776 bytes");
        refused(
            &format!("{}{}{}", &good[..start], "@@@@", &good[end..]),
            "base64",
        );
    }

    #[test]
    fn never_panics_on_mutated_text() {
        let mut seed = 99u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as usize
        };
        let alphabet = b"<>/=\"' AZaz09+-.e\n&;!?[]kind";
        for ascii in [false, true] {
            let base = sample(true).write_vtu(ascii).into_bytes();
            for _ in 0..3000 {
                let mut b = base.clone();
                for _ in 0..1 + next() % 4 {
                    let k = next() % b.len();
                    match next() % 3 {
                        0 => b[k] = alphabet[next() % alphabet.len()],
                        1 => b.insert(k, alphabet[next() % alphabet.len()]),
                        _ => {
                            b.truncate(k.max(1));
                        }
                    }
                }
                let text = String::from_utf8(b).unwrap();
                let _ = ParticleSet::read_vtu(&text);
            }
        }
    }
}
