//! Polars CSV scanning with explicit schemas, and precise diagnostics when a file is bad.
//!
//! Files are read with polars' eager, public CSV reader ([`CsvReader`]): an explicit schema
//! (every column typed, the unneeded ones as text), a projection onto the needed columns,
//! nothing inferred. A file without quote characters is memory-mapped and its body split at
//! line ends into chunks that are parsed in parallel, each chunk by its own reader from
//! memory; a file with a `"` anywhere is read whole by one reader that knows about quoted
//! fields and newlines. [`scan_sampled`] parses only the rows on a frame grid (highD's 5 Hz of
//! 25 Hz tracks) and checks the others without parsing their numbers. When polars rejects a
//! file, a slow
//! row-by-row pass with the `csv` crate finds the first bad cell so the error can name its
//! row and column (polars' own messages often cannot).

use std::fs::File;
use std::io::{BufRead, BufReader, Cursor};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use polars::prelude::*;
use rayon::prelude::*;

use crate::error::IngestError;

/// Type of a needed column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Int,
    Float,
    Str,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct ColSpec {
    pub name: &'static str,
    pub kind: Kind,
}

pub(crate) const fn int(name: &'static str) -> ColSpec {
    ColSpec {
        name,
        kind: Kind::Int,
    }
}
pub(crate) const fn float(name: &'static str) -> ColSpec {
    ColSpec {
        name,
        kind: Kind::Float,
    }
}
pub(crate) const fn string(name: &'static str) -> ColSpec {
    ColSpec {
        name,
        kind: Kind::Str,
    }
}

/// Reads the header line of a CSV file (BOM and CR stripped).
pub(crate) fn read_header(path: &Path) -> Result<Vec<String>, IngestError> {
    let f = File::open(path).map_err(|source| IngestError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let mut line = String::new();
    let mut rd = BufReader::new(f);
    let n = rd.read_line(&mut line).map_err(|e| match e.kind() {
        std::io::ErrorKind::InvalidData => IngestError::file(path, "header is not valid UTF-8"),
        _ => IngestError::Io {
            file: path.to_path_buf(),
            source: e,
        },
    })?;
    if n == 0 || line.trim().is_empty() {
        return Err(IngestError::file(path, "empty file (no header line)"));
    }
    let line = line.trim_start_matches('\u{feff}');
    Ok(line
        .trim_end_matches(['\n', '\r'])
        .split(',')
        .map(|s| s.trim().to_string())
        .collect())
}

/// Scans `path` and returns a DataFrame holding exactly `cols`, in file row order, with no
/// nulls and (for float columns) only finite values.
pub(crate) fn scan(path: &Path, cols: &[ColSpec]) -> Result<DataFrame, IngestError> {
    let layout = Layout::of(path, cols)?;
    let parsed = read_file(path, layout.schema.clone(), layout.projection.clone())?;
    layout.checked(path, parsed, &RowMap(None))
}

/// The header of a file and what a scan of some of its columns hands polars.
struct Layout<'a> {
    cols: &'a [ColSpec],
    header: Vec<String>,
    /// Every column typed: the needed ones as asked, the others as text.
    schema: SchemaRef,
    /// The needed columns' indices into the header, ascending.
    projection: Arc<Vec<usize>>,
}

impl<'a> Layout<'a> {
    /// Reads the header of `path`: every column of `cols` must be there, no name twice.
    fn of(path: &Path, cols: &'a [ColSpec]) -> Result<Self, IngestError> {
        let header = read_header(path)?;
        for c in cols {
            if !header.iter().any(|h| h == c.name) {
                return Err(IngestError::MissingColumn {
                    file: path.to_path_buf(),
                    column: c.name.to_string(),
                });
            }
        }
        let mut seen = std::collections::HashSet::new();
        if let Some(dup) = header.iter().find(|h| !seen.insert(h.as_str())) {
            return Err(IngestError::file(path, format!("duplicate column `{dup}`")));
        }
        let schema: Schema = header
            .iter()
            .map(|h| {
                let dtype = match cols.iter().find(|c| c.name == h) {
                    Some(c) => match c.kind {
                        Kind::Int => DataType::Int64,
                        Kind::Float => DataType::Float64,
                        Kind::Str => DataType::String,
                    },
                    None => DataType::String,
                };
                Field::new(h.as_str().into(), dtype)
            })
            .collect();
        let mut projection: Vec<usize> = cols
            .iter()
            .filter_map(|c| header.iter().position(|h| h == c.name))
            .collect();
        projection.sort_unstable();
        Ok(Self {
            cols,
            header,
            schema: Arc::new(schema),
            projection: Arc::new(projection),
        })
    }

    /// Index of column `name` in the header.
    fn index(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// The columns of `cols` in their order, after checking that the frame polars read has
    /// rows, no nulls and only finite floats; a rejection by polars is diagnosed row by
    /// row. `rows` says which file row each of the frame's rows is.
    fn checked(
        &self,
        path: &Path,
        parsed: PolarsResult<Parsed>,
        rows: &RowMap,
    ) -> Result<DataFrame, IngestError> {
        let cols = self.cols;
        let parsed = parsed.and_then(|(df, finite)| {
            let finite: Vec<(PlSmallStr, bool)> = df
                .get_column_names_owned()
                .into_iter()
                .zip(finite)
                .collect();
            Ok((df.select(cols.iter().map(|c| c.name))?, finite))
        });
        let (df, finite) = match parsed {
            Ok(read) => read,
            Err(e) => {
                return Err(diagnose(path, &self.header, cols)
                    .unwrap_or_else(|| IngestError::file(path, format!("cannot parse: {e}"))));
            }
        };
        if df.height() == 0 {
            return Err(IngestError::file(path, "no data rows"));
        }
        for c in cols {
            // only a column in which the reading saw a non-finite value is searched for it
            let finite = finite
                .iter()
                .find(|(name, _)| name == c.name)
                .is_some_and(|&(_, ok)| ok);
            let column = df
                .column(c.name)
                .map_err(|e| IngestError::file(path, e.to_string()))?;
            if column.null_count() > 0 {
                let s = column.as_materialized_series();
                let idx = s
                    .is_null()
                    .iter()
                    .position(|v| v == Some(true))
                    .unwrap_or(0);
                return Err(IngestError::cell(
                    path,
                    rows.line(idx),
                    c.name,
                    "missing value",
                ));
            }
            if !finite {
                let ca = column
                    .f64()
                    .map_err(|e| IngestError::file(path, e.to_string()))?;
                if let Some(idx) = ca.into_no_null_iter().position(|v| !v.is_finite()) {
                    return Err(IngestError::cell(
                        path,
                        rows.line(idx),
                        c.name,
                        "not a finite number",
                    ));
                }
            }
        }
        Ok(df)
    }
}

/// A frame as read, and whether each of its columns holds only finite values.
type Parsed = (DataFrame, Vec<bool>);

/// Reads the CSV file at `path` (a header line, then the body) with `schema`, keeping the
/// columns of `projection` (sorted indices into `schema`), and whether each column read
/// holds only finite values (see [`finite_columns`]). The outer error is an I/O failure;
/// the inner one polars' verdict on the text.
///
/// The file is memory-mapped (no copy, no fresh pages). Without any `"` in it, a chunk
/// boundary is simply the next `\n`, so the body is split into chunks handed out from the
/// caller's rayon pool, one reader each. polars' reader finds its own work pieces in a
/// serial, scalar line-counting pass (about a third of the CPU time of a highD read); over
/// the whole file that pass would come before any parsing, per chunk it runs in parallel.
/// A file with a `"` is read whole, quote-aware, by one reader.
fn read_file(
    path: &Path,
    schema: SchemaRef,
    projection: Arc<Vec<usize>>,
) -> Result<PolarsResult<Parsed>, IngestError> {
    let map = map_file(path)?;
    let bytes: &[u8] = &map;
    let (head, body) = split_header(bytes);
    let quoted = || {
        read_csv(bytes, true, Some(b'"'), None, &schema, &projection).map(|df| {
            let finite = finite_columns(&df);
            (df, finite)
        })
    };
    Ok(if head.contains(&b'"') {
        quoted()
    } else {
        read_body_chunks(body, &schema, &projection).unwrap_or_else(quoted)
    })
}

/// The file at `path`, memory-mapped (no copy, no fresh pages).
fn map_file(path: &Path) -> Result<memmap2::Mmap, IngestError> {
    let file = File::open(path).map_err(|source| IngestError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    // SAFETY: the map is read-only and its callers drop it before they return; like polars'
    // own file reader, it relies on nobody truncating the file while it is being read.
    unsafe { memmap2::Mmap::map(&file) }
        .map_err(|e| IngestError::file(path, format!("cannot map: {e}")))
}

/// (header line with its `\n`, body) of a file's bytes.
fn split_header(bytes: &[u8]) -> (&[u8], &[u8]) {
    let body_at = memchr::memchr(b'\n', bytes).map_or(bytes.len(), |p| p + 1);
    bytes.split_at(body_at)
}

/// One public polars CSV reader over `bytes` in memory: explicit schema and projection,
/// no inference, no error on an empty body (the caller reports "no data rows" itself).
fn read_csv(
    bytes: &[u8],
    has_header: bool,
    quote_char: Option<u8>,
    n_threads: Option<usize>,
    schema: &SchemaRef,
    projection: &Arc<Vec<usize>>,
) -> PolarsResult<DataFrame> {
    CsvReadOptions::default()
        .with_has_header(has_header)
        .with_schema(Some(schema.clone()))
        .with_projection(Some(projection.clone()))
        .with_raise_if_empty(false)
        .with_n_threads(n_threads)
        .map_parse_options(|o| {
            // polars' parser itself ignores the fields after the last projected one when
            // only some columns are read; saying so keeps it from also checking the field
            // count of a headerless chunk's first line, so that every line of a file gets
            // the same rule wherever the chunk boundaries fall
            o.with_quote_char(quote_char)
                .with_truncate_ragged_lines(projection.len() < schema.len())
        })
        .into_reader_with_file_handle(Cursor::new(bytes))
        .finish()
}

/// Parses a CSV body (no header), split at line ends into chunks that are parsed in
/// parallel (handed out from the rayon pool the caller runs on), each by its own reader;
/// the chunks' frames are stacked in file order (one or more chunks each, see [`Rows`]).
/// Each chunk's columns are checked for finite values right after parsing, while they are
/// still in cache (a pass over the whole frame afterwards reads them back from memory).
/// `None` if the body has a `"` anywhere: each chunk looks for one before parsing (in
/// parallel, rather than a serial pass over the whole file first), and once one has been
/// seen the chunks not yet parsed are skipped.
fn read_body_chunks(
    body: &[u8],
    schema: &SchemaRef,
    projection: &Arc<Vec<usize>>,
) -> Option<PolarsResult<Parsed>> {
    let bounds = chunk_bounds(body);
    let quote_seen = AtomicBool::new(false);
    let parts: Vec<Option<PolarsResult<Parsed>>> = bounds
        .par_windows(2)
        .map(|w| {
            let chunk = &body[w[0]..w[1]];
            // memchr's vector search: the standard library's scans a word at a time
            if quote_seen.load(Ordering::Relaxed) || memchr::memchr(b'"', chunk).is_some() {
                quote_seen.store(true, Ordering::Relaxed);
                return None;
            }
            Some(
                read_csv(chunk, false, None, Some(1), schema, projection).map(|df| {
                    let finite = finite_columns(&df);
                    (df, finite)
                }),
            )
        })
        .collect();
    if quote_seen.into_inner() {
        return None;
    }
    Some(stack(parts.into_iter().flatten(), schema, projection))
}

/// Which rows a sampled scan ([`scan_sampled`]) parses: those whose integer `frame` is a
/// multiple of `step`, in a file whose rows are grouped by `id` (ids never decrease) with
/// frames increasing within each id.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sampling<'a> {
    pub frame: &'static str,
    pub id: &'static str,
    /// Columns that must hold a positive number on every row, parsed or not.
    pub positive: &'a [&'static str],
    pub step: i64,
}

/// What [`scan_sampled`] read.
pub(crate) struct Sampled {
    /// The needed columns of the rows parsed, as [`scan`] returns them.
    pub df: DataFrame,
    /// Data rows in the file, parsed or not.
    pub lines: usize,
    /// Where the rows of `df` are in the file.
    pub rows: RowMap,
    /// Where rows were skipped: every id of the file in order, with its first data row
    /// (0-based), so that an id none of whose rows was parsed is not lost. `None`: every
    /// row was parsed.
    pub ids: Option<Vec<(i64, u32)>>,
}

/// The file rows of a frame's rows.
pub(crate) struct RowMap(
    /// File data row (0-based) of each row of the frame; `None`: the same row.
    Option<Vec<u32>>,
);

impl RowMap {
    /// The file row (1-based, as errors count rows) of row `r` of the frame.
    pub(crate) fn line(&self, r: usize) -> usize {
        self.0.as_ref().map_or(r, |v| v[r] as usize) + 1
    }
}

/// [`scan`] of only the rows `sampling` keeps, where the file allows it: polars parses the
/// kept rows, which are copied out of the memory-mapped file; every other row is checked
/// without being parsed: its structure (the header's field count, no empty field, only
/// characters of numbers: digits, `.`, `,`, `+`, `-`, `e`, `E`), its `frame` and `id` (as
/// integers, grouped and increasing as [`Sampling`] says) and its positive columns (no
/// minus sign, a non-zero digit before any exponent). A file that fails any of these checks, has
/// a `"` anywhere or keeps no row is scanned whole, so the error is exactly [`scan`]'s; the
/// one thing such checks let through is a malformed number built of those characters
/// (`1.2.3`) in a row that is not parsed.
pub(crate) fn scan_sampled(
    path: &Path,
    cols: &[ColSpec],
    sampling: &Sampling,
) -> Result<Sampled, IngestError> {
    let layout = Layout::of(path, cols)?;
    if let Some(plan) = SamplePlan::new(&layout, sampling) {
        let map = map_file(path)?;
        let (head, body) = split_header(&map);
        if !head.contains(&b'"')
            && let Some((parsed, rows)) = read_sampled(body, &layout, &plan)
        {
            let map = RowMap(Some(rows.rows));
            let df = layout.checked(path, parsed, &map)?;
            return Ok(Sampled {
                df,
                lines: rows.lines,
                rows: map,
                ids: Some(rows.ids),
            });
        }
    }
    let parsed = read_file(path, layout.schema.clone(), layout.projection.clone())?;
    let df = layout.checked(path, parsed, &RowMap(None))?;
    Ok(Sampled {
        lines: df.height(),
        df,
        rows: RowMap(None),
        ids: None,
    })
}

/// A [`Sampling`] in header positions.
struct SamplePlan {
    frame: usize,
    id: usize,
    positive: Vec<usize>,
    /// Fields a row must have.
    fields: usize,
    /// Fields a row's checks read (the leading ones).
    read: usize,
    step: i64,
}

impl SamplePlan {
    /// `None` where the sampling cannot apply (a column it names is not in the header, or
    /// `step` < 1).
    fn new(layout: &Layout, s: &Sampling) -> Option<Self> {
        let frame = layout.index(s.frame)?;
        let id = layout.index(s.id)?;
        let positive = s
            .positive
            .iter()
            .map(|c| layout.index(c))
            .collect::<Option<Vec<_>>>()?;
        let read = positive.iter().chain([&frame, &id]).max()? + 1;
        (s.step >= 1 && frame != id).then_some(Self {
            frame,
            id,
            positive,
            fields: layout.header.len(),
            read,
            step: s.step,
        })
    }
}

/// File rows of a sampled reading.
struct SampledRows {
    /// Data rows of the body.
    lines: usize,
    /// 0-based data row of each row parsed.
    rows: Vec<u32>,
    /// Each id with its first data row (see [`Sampled::ids`]).
    ids: Vec<(i64, u32)>,
}

/// The kept rows of one chunk of the body, and what the checks across chunks need.
struct Pick {
    /// The kept lines, line ends included.
    kept: Vec<u8>,
    /// Their 0-based line numbers within the chunk.
    rows: Vec<u32>,
    /// Each id whose rows start in the chunk (or continue from the previous one), with
    /// the line its rows start on.
    ids: Vec<(i64, u32)>,
    /// Lines in the chunk.
    lines: usize,
    /// (id, frame) of the chunk's first and last lines.
    first: (i64, i64),
    last: (i64, i64),
}

/// The body's kept rows parsed (in file order) and their file rows, or `None` when some row
/// fails the checks of [`scan_sampled`] or no row is kept. Chunks are picked and parsed in
/// parallel, as in [`read_body_chunks`].
fn read_sampled(
    body: &[u8],
    layout: &Layout,
    plan: &SamplePlan,
) -> Option<(PolarsResult<Parsed>, SampledRows)> {
    let bounds = chunk_bounds(body);
    let failed = AtomicBool::new(false);
    let parts: Vec<Option<(Pick, Option<PolarsResult<Parsed>>)>> = bounds
        .par_windows(2)
        .map(|w| {
            if failed.load(Ordering::Relaxed) {
                return None;
            }
            let Some(pick) = pick_lines(&body[w[0]..w[1]], plan) else {
                failed.store(true, Ordering::Relaxed);
                return None;
            };
            let parsed = (!pick.kept.is_empty()).then(|| {
                read_csv(
                    &pick.kept,
                    false,
                    None,
                    Some(1),
                    &layout.schema,
                    &layout.projection,
                )
                .map(|df| {
                    let finite = finite_columns(&df);
                    (df, finite)
                })
            });
            Some((pick, parsed))
        })
        .collect();
    if failed.into_inner() {
        return None;
    }
    let parts: Vec<(Pick, Option<PolarsResult<Parsed>>)> =
        parts.into_iter().collect::<Option<_>>()?;
    if parts
        .windows(2)
        .any(|p| !in_order(p[0].0.last, p[1].0.first))
    {
        return None;
    }
    let mut rows = Vec::new();
    let mut ids: Vec<(i64, u32)> = Vec::new();
    let mut lines = 0usize;
    let mut frames = Vec::new();
    for (pick, parsed) in parts {
        let at = u32::try_from(lines).ok()?;
        // every row number of the file must fit a u32 (else the whole scan reads it)
        u32::try_from(lines + pick.lines).ok()?;
        rows.extend(pick.rows.iter().map(|&r| at + r));
        for &(id, r) in &pick.ids {
            // an id's rows that go on from the previous chunk
            if ids.last().is_none_or(|&(last, _)| last != id) {
                ids.push((id, at + r));
            }
        }
        lines += pick.lines;
        frames.extend(parsed);
    }
    if rows.is_empty() {
        return None;
    }
    let parsed = stack(frames.into_iter(), &layout.schema, &layout.projection);
    Some((parsed, SampledRows { lines, rows, ids }))
}

/// Whether the row `next` (id, frame) may follow the row `prev`: a later id, or the same
/// id at a later frame.
fn in_order(prev: (i64, i64), next: (i64, i64)) -> bool {
    next.0 > prev.0 || (next.0 == prev.0 && next.1 > prev.1)
}

/// The kept lines of a chunk of whole lines (see [`read_sampled`]), or `None` when a line
/// fails a check.
fn pick_lines(chunk: &[u8], plan: &SamplePlan) -> Option<Pick> {
    // an empty field inside a line (a row's first and last fields are checked below)
    if memchr::memmem::find(chunk, b",,").is_some() {
        return None;
    }
    let mut kept = Vec::with_capacity(chunk.len() / plan.step as usize + 256);
    let mut rows = Vec::new();
    let mut ids = Vec::new();
    let mut fields: Vec<&[u8]> = Vec::with_capacity(plan.read);
    let mut first = None;
    let mut last = (i64::MIN, i64::MIN);
    let mut rem = 0;
    let mut line_no = 0u32;
    let mut start = 0;
    while start < chunk.len() {
        let end = memchr::memchr(b'\n', &chunk[start..]).map_or(chunk.len(), |e| start + e);
        let next = (end + 1).min(chunk.len());
        let mut line = &chunk[start..end];
        if let [rest @ .., b'\r'] = line {
            line = rest;
        }
        let (numeric, commas) = number_text(line);
        if !numeric
            || commas + 1 != plan.fields
            || line.first() == Some(&b',')
            || line.last() == Some(&b',')
        {
            return None;
        }
        // the leading fields the checks read (the line has enough: its commas were counted)
        fields.clear();
        let mut from = 0;
        for (k, &b) in line.iter().enumerate() {
            if b == b',' {
                fields.push(&line[from..k]);
                from = k + 1;
                if fields.len() == plan.read {
                    break;
                }
            }
        }
        if fields.len() < plan.read {
            fields.push(&line[from..]);
        }
        let frame = parse_int(fields[plan.frame])?;
        let id = parse_int(fields[plan.id])?;
        if !plan.positive.iter().all(|&k| looks_positive(fields[k])) {
            return None;
        }
        // frame mod step: counted on from the previous line where the frame is its next
        // (most lines), so that few lines pay a 64-bit division
        if first.is_none() {
            first = Some((id, frame));
            rem = frame.rem_euclid(plan.step);
        } else if !in_order(last, (id, frame)) {
            return None;
        } else if id == last.0 && frame == last.1 + 1 {
            rem = if rem + 1 == plan.step { 0 } else { rem + 1 };
        } else {
            rem = frame.rem_euclid(plan.step);
        }
        if line_no == 0 || id != last.0 {
            ids.push((id, line_no));
        }
        last = (id, frame);
        if rem == 0 {
            kept.extend_from_slice(&chunk[start..next]);
            rows.push(line_no);
        }
        line_no = line_no.checked_add(1)?;
        start = next;
    }
    Some(Pick {
        kept,
        rows,
        ids,
        lines: line_no as usize,
        first: first?,
        last,
    })
}

/// (whether `line` holds only characters of numbers and commas, its number of commas).
/// Without early exits and in blocks of 32 bytes with byte-wide counts, so that the loop
/// vectorises (a count widened to 64 bits per byte ran four bytes per step).
fn number_text(line: &[u8]) -> (bool, usize) {
    // `+ , - .` and the digits are 0x2B..=0x39 bar `/`; `e` and `E` differ in bit 0x20
    let allowed =
        |b: u8| ((b.wrapping_sub(b'+') <= b'9' - b'+') & (b != b'/')) | ((b | 0x20) == b'e');
    let block = |bytes: &[u8]| {
        let mut ok = true;
        let mut commas = 0u8;
        for &b in bytes {
            ok &= allowed(b);
            commas += u8::from(b == b',');
        }
        (ok, commas)
    };
    let mut blocks = line.chunks_exact(32);
    let (mut ok, mut commas) = (true, 0usize);
    for b in &mut blocks {
        let (k, c) = block(b);
        ok &= k;
        commas += usize::from(c);
    }
    let (k, c) = block(blocks.remainder());
    (ok & k, commas + usize::from(c))
}

/// An integer written as an optional `-` and 1 to 18 digits (anything else, though polars
/// might read it, sends the file to the whole scan).
fn parse_int(text: &[u8]) -> Option<i64> {
    let (neg, digits) = match text {
        [b'-', rest @ ..] => (true, rest),
        _ => (false, text),
    };
    if digits.is_empty() || digits.len() > 18 {
        return None;
    }
    let mut v = 0i64;
    for &b in digits {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v * 10 + i64::from(d);
    }
    Some(if neg { -v } else { v })
}

/// Whether a number's text (already known to hold only number characters) is positive:
/// no `-` in front and a non-zero digit before any exponent.
fn looks_positive(text: &[u8]) -> bool {
    text.first() != Some(&b'-')
        && text
            .iter()
            .take_while(|&&b| b != b'e' && b != b'E')
            .any(|&b| (b'1'..=b'9').contains(&b))
}

/// The chunks' frames stacked in order (the empty frame of the projection for none), and
/// whether each column is finite in all of them.
fn stack(
    parts: impl Iterator<Item = PolarsResult<Parsed>>,
    schema: &Schema,
    projection: &[usize],
) -> PolarsResult<Parsed> {
    let mut out: Option<Parsed> = None;
    for part in parts {
        let (df, finite) = part?;
        match &mut out {
            None => out = Some((df, finite)),
            Some((acc, all)) => {
                acc.vstack_mut_owned(df)?;
                all.iter_mut().zip(finite).for_each(|(a, f)| *a &= f);
            }
        }
    }
    Ok(out.unwrap_or_else(|| {
        let df = DataFrame::empty_with_schema(&projected_schema(schema, projection));
        let finite = vec![true; df.width()];
        (df, finite)
    }))
}

/// Whether each column of `df` holds only finite values (true for a column that is not
/// floating-point). Without an early exit, so that the loop vectorises; the values under
/// nulls count too, which can only make the caller look for a bad value it will not find.
fn finite_columns(df: &DataFrame) -> Vec<bool> {
    df.columns()
        .iter()
        .map(|c| {
            c.f64().map_or(true, |ca| {
                ca.downcast_iter()
                    .all(|a| a.values().iter().fold(true, |all, v| all & v.is_finite()))
            })
        })
        .collect()
}

fn projected_schema(schema: &Schema, projection: &[usize]) -> Schema {
    projection
        .iter()
        .filter_map(|&i| schema.get_at_index(i))
        .map(|(name, dtype)| Field::new(name.clone(), dtype.clone()))
        .collect()
}

/// Offsets that split `body` into chunks of about [`chunk_target`] bytes, each ending just
/// after a `\n` (the last one at the end of `body`); `[0]` for an empty body.
fn chunk_bounds(body: &[u8]) -> Vec<usize> {
    let target = chunk_target(body.len());
    let mut bounds = vec![0];
    let mut pos = 0;
    while body.len() - pos > target {
        match memchr::memchr(b'\n', &body[pos + target..]) {
            Some(k) if pos + target + k + 1 < body.len() => {
                pos += target + k + 1;
                bounds.push(pos);
            }
            _ => break,
        }
    }
    if !body.is_empty() {
        bounds.push(body.len());
    }
    bounds
}

/// Chunk size: a few chunks per thread so that work stealing balances files of different
/// sizes, at most a few MiB so a chunk's text and columns stay in cache. Debug and unit-test
/// builds use tiny chunks so that the tests cross many chunk boundaries.
fn chunk_target(len: usize) -> usize {
    let min = if cfg!(debug_assertions) || cfg!(test) {
        256
    } else {
        256 << 10
    };
    let per_thread = len.div_ceil(4 * rayon::current_num_threads().max(1));
    per_thread.clamp(min, 4 << 20)
}

/// Row-by-row check of a file polars rejected: the first malformed record or cell.
fn diagnose(path: &Path, header: &[String], cols: &[ColSpec]) -> Option<IngestError> {
    let mut rd = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_path(path)
        .ok()?;
    let idx: Vec<(usize, ColSpec)> = cols
        .iter()
        .filter_map(|c| header.iter().position(|h| h == c.name).map(|k| (k, *c)))
        .collect();
    for (i, rec) in rd.byte_records().enumerate() {
        let row = i + 1;
        let rec = match rec {
            Ok(r) => r,
            Err(e) => return Some(IngestError::cell(path, row, "-", e.to_string())),
        };
        if rec.len() != header.len() {
            let column = header.get(rec.len()).map_or("-", |s| s.as_str());
            return Some(IngestError::cell(
                path,
                row,
                column,
                format!("expected {} fields, found {}", header.len(), rec.len()),
            ));
        }
        for (k, c) in &idx {
            let raw = &rec[*k];
            let Ok(text) = std::str::from_utf8(raw) else {
                return Some(IngestError::cell(path, row, c.name, "not valid UTF-8"));
            };
            let text = text.trim();
            let ok = match c.kind {
                Kind::Int => text.parse::<i64>().is_ok(),
                Kind::Float => text.parse::<f64>().is_ok(),
                Kind::Str => true,
            };
            if text.is_empty() {
                return Some(IngestError::cell(path, row, c.name, "missing value"));
            }
            if !ok {
                let what = if c.kind == Kind::Int {
                    "an integer"
                } else {
                    "a number"
                };
                return Some(IngestError::cell(
                    path,
                    row,
                    c.name,
                    format!("`{}` is not {what}", truncate(text, 40)),
                ));
            }
        }
    }
    None
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        s.chars().take(n).collect::<String>() + "…"
    }
}

/// A float column as a slice (the scan guarantees no nulls).
pub(crate) fn f64s(df: &DataFrame, name: &str) -> Vec<f64> {
    let ca = df
        .column(name)
        .and_then(|c| c.f64())
        .expect("scanned column");
    let mut out = Vec::with_capacity(ca.len());
    for arr in ca.downcast_iter() {
        out.extend_from_slice(arr.values());
    }
    out
}

/// An integer column as a vector (the scan guarantees no nulls).
pub(crate) fn i64s(df: &DataFrame, name: &str) -> Vec<i64> {
    let ca = df
        .column(name)
        .and_then(|c| c.i64())
        .expect("scanned column");
    let mut out = Vec::with_capacity(ca.len());
    for arr in ca.downcast_iter() {
        out.extend_from_slice(arr.values());
    }
    out
}

/// Row positions of a scanned frame whose columns are read in place, chunk by chunk (the
/// scan yields one or more chunks per parsed piece of the file; copying every column into one
/// vector cost more than the row loop that reads them).
pub(crate) struct Rows {
    /// First row of each chunk.
    starts: Vec<usize>,
}

impl Rows {
    /// Aligns the chunks of all columns of `df` (a no-op for a scanned frame) and records
    /// where each chunk starts.
    pub(crate) fn of(df: &mut DataFrame) -> Self {
        df.align_chunks();
        let mut starts = Vec::new();
        let mut at = 0;
        if let Some(c) = df.columns().first() {
            for len in c.as_materialized_series().chunk_lengths() {
                starts.push(at);
                at += len;
            }
        }
        if starts.is_empty() {
            starts.push(0);
        }
        Self { starts }
    }
    /// (chunk, index within the chunk) of row `r`, which lies in chunk `k` or a later
    /// one: rows visited in ascending order mostly stay in their chunk or step to the
    /// next, which costs no search.
    #[inline]
    pub(crate) fn locate_from(&self, k: usize, r: usize) -> (usize, usize) {
        let k = match self.starts.get(k + 1) {
            Some(&next) if next <= r => k + self.starts[k + 1..].partition_point(|&s| s <= r),
            _ => k,
        };
        (k, r - self.starts[k])
    }
}

/// A scanned column read in place, one slice per chunk (see [`Rows`]).
pub(crate) struct Parts<'a, T>(pub(crate) Vec<&'a [T]>);

impl<'a, T> Parts<'a, T> {
    /// Rows `from..from + len` of chunk `k`.
    #[inline]
    pub(crate) fn run(&self, k: usize, from: usize, len: usize) -> &'a [T] {
        &self.0[k][from..from + len]
    }
}

/// A float column in place (the scan guarantees no nulls).
pub(crate) fn f64_parts<'a>(df: &'a DataFrame, name: &str) -> Parts<'a, f64> {
    let ca = df
        .column(name)
        .and_then(|c| c.f64())
        .expect("scanned column");
    Parts(ca.downcast_iter().map(|a| &a.values()[..]).collect())
}

/// An integer column in place (the scan guarantees no nulls).
pub(crate) fn i64_parts<'a>(df: &'a DataFrame, name: &str) -> Parts<'a, i64> {
    let ca = df
        .column(name)
        .and_then(|c| c.i64())
        .expect("scanned column");
    Parts(ca.downcast_iter().map(|a| &a.values()[..]).collect())
}

/// A string column as owned strings.
pub(crate) fn strs(df: &DataFrame, name: &str) -> Vec<String> {
    let ca = df
        .column(name)
        .and_then(|c| c.str())
        .expect("scanned column");
    ca.iter().map(|s| s.unwrap_or("").to_string()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_schema() -> Schema {
        [
            ("a", DataType::Int64),
            ("b", DataType::Float64),
            ("skip", DataType::String),
            ("c", DataType::Int64),
            ("s", DataType::String),
        ]
        .into_iter()
        .map(|(n, t)| Field::new(n.into(), t))
        .collect()
    }

    /// Text variants: chunk boundaries, a missing final newline, CRLF, ragged and empty rows,
    /// bad values, quoted fields (with separators, newlines and escaped quotes inside).
    fn variants() -> Vec<String> {
        let header = "a,b,skip,c,s\n";
        let mut body = String::new();
        for i in 0..3000 {
            body += &format!("{i},{}.25,zz{i},{},x{}\n", i / 2, -i, i % 7);
        }
        let mut quoted = String::new();
        for i in 0..500 {
            quoted += &format!("{i},{}.5,\"z,{i}\n\",{},\"q\"\"{}\"\n", i / 2, -i, i % 7);
        }
        vec![
            format!("{header}{body}"),
            format!("{header}{}", body.trim_end()),
            format!("{header}{}", body.replace('\n', "\r\n")),
            format!("{header}{body}5,1.0\n"),
            format!("{header}{body}1,2,3,4,5,6,7\n"),
            format!("{header}1,abc,x,3,y\n"),
            format!("{header}1,,x,3,y\n"),
            format!("{header}1,2.0,x,3,\n"),
            header.to_string(),
            format!("{header}{quoted}"),
            format!("{header}{}", quoted.trim_end()),
            format!("{header}{body}{quoted}"),
            format!("{header}{quoted}\"7\",\"1.5\",x,\"3\",y\n"),
            format!("\"a\",\"b\",skip,c,s\n{body}"),
            format!("{header}{}", body.replace('\n', "\r\n") + &quoted),
        ]
    }

    /// An unterminated quote swallows the rest of the file, so the needed columns after it
    /// are missing: an error naming the file, whether some or all columns are read.
    #[test]
    fn an_unterminated_quote_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(
            &path,
            "a,b,skip,c,s\n1,2.0,x,3,y\n1,2.0,\"unterminated,3,y\n",
        )
        .unwrap();
        for cols in [
            &[int("a"), int("c")][..],
            &[int("a"), float("b"), int("c"), string("s")],
        ] {
            let e = scan(&path, cols).unwrap_err();
            assert!(e.to_string().contains("t.csv"), "{e}");
        }
    }

    /// A blank line in the body is a row of nulls to polars (the `csv` crate skips it), so
    /// the scan reports it as a missing value on that row, quoted file or not.
    #[test]
    fn a_blank_line_is_a_row_of_nulls() {
        let header = "a,b,skip,c,s\n";
        let row = "1,2.5,x,3,y\n";
        for (text, blank_row) in [
            (format!("{header}{}\n", row.repeat(300)), 301),
            (format!("{header}{}\n{row}", row.repeat(7)), 8),
            (
                format!("{header}{}\n", row.repeat(30) + "1,2.5,\"q,\",3,y\n"),
                32,
            ),
        ] {
            let (got, _) = read_and_reference(&text, &[0, 1, 3, 4]);
            let got = got.expect("read");
            assert!(got.iter().all(|c| c.len() >= blank_row));
            assert_eq!(got[0][blank_row - 1], Cell::Int(None));
            assert_eq!(got[3][blank_row - 1], Cell::Str(None));
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("t.csv");
            std::fs::write(&path, &text).unwrap();
            match scan(&path, &[int("a"), float("b")]) {
                Err(IngestError::Cell {
                    row,
                    column,
                    message,
                    ..
                }) => assert_eq!(
                    (row, column.as_str(), message.as_str()),
                    (blank_row, "a", "missing value")
                ),
                other => panic!("{other:?}"),
            }
        }
    }

    /// One typed cell of the reference reading: `None` is a null.
    #[derive(Debug, Clone, PartialEq)]
    enum Cell {
        Int(Option<i64>),
        Float(Option<f64>),
        Str(Option<String>),
    }

    /// The reference reader: the `csv` crate's RFC 4180 parser (quotes, CRLF), then each
    /// projected field typed by the standard library's parsers. An empty field is a null, so
    /// are the missing fields of a short record (polars' rule; the scan then reports the
    /// first null of a needed column as a missing value); the extra fields of a long record
    /// are ignored when only some columns are read and an error otherwise (polars' rule
    /// too). `None` when the text is not a valid table of `schema`.
    fn reference(text: &[u8], schema: &Schema, projection: &[usize]) -> Option<Vec<Vec<Cell>>> {
        let mut rd = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .from_reader(text);
        let mut cols: Vec<Vec<Cell>> = vec![Vec::new(); projection.len()];
        for rec in rd.records() {
            let rec = rec.ok()?;
            if rec.len() > schema.len() && projection.len() == schema.len() {
                return None;
            }
            for (out, &k) in cols.iter_mut().zip(projection) {
                let raw = rec.get(k).unwrap_or("");
                let cell = match schema.get_at_index(k)?.1 {
                    DataType::Int64 => Cell::Int(match raw {
                        "" => None,
                        v => Some(v.parse().ok()?),
                    }),
                    DataType::Float64 => Cell::Float(match raw {
                        "" => None,
                        v => Some(v.parse().ok()?),
                    }),
                    _ => Cell::Str((!raw.is_empty()).then(|| raw.to_string())),
                };
                out.push(cell);
            }
        }
        Some(cols)
    }

    /// The same frame as [`Cell`]s.
    fn cells(df: &DataFrame) -> Vec<Vec<Cell>> {
        df.columns()
            .iter()
            .map(|c| match c.dtype() {
                DataType::Int64 => c.i64().unwrap().iter().map(Cell::Int).collect(),
                DataType::Float64 => c.f64().unwrap().iter().map(Cell::Float).collect(),
                _ => c
                    .str()
                    .unwrap()
                    .iter()
                    .map(|v| Cell::Str(v.map(str::to_string)))
                    .collect(),
            })
            .collect()
    }

    /// A field of column kind `kind` (0 int, 1 float, 2 text) in CSV text, from `pick`.
    fn field(kind: usize, pick: (u8, i64, bool)) -> String {
        let (style, v, quote) = pick;
        let text = match (kind, style % 8) {
            (_, 0) => String::new(),
            (0, _) => v.to_string(),
            (1, 1) => format!("{:e}", v as f64 / 64.0),
            (1, _) => format!("{}", v as f64 / 8.0),
            (_, 1) => format!("x,{v}"),
            (_, 2) => format!("line\nbreak{v}"),
            (_, 3) => format!("say \"{v}\""),
            (_, _) => format!("t{v}"),
        };
        let needs = text.contains([',', '\n', '"']);
        if needs || (quote && !text.is_empty()) {
            format!("\"{}\"", text.replace('"', "\"\""))
        } else {
            text
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 160,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0xC5F),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Whatever the text (quoted or not, CRLF or LF, final newline or not, a bad cell
        /// or a ragged row somewhere), the reader returns what the reference reader reads,
        /// or fails where the reference finds no valid table.
        #[test]
        fn reads_like_the_reference_parser(
            rows in proptest::collection::vec(
                proptest::collection::vec(
                    (0u8..8, -100_000i64..100_000, proptest::prelude::any::<bool>()),
                    5,
                ),
                0..400,
            ),
            crlf in proptest::prelude::any::<bool>(),
            final_newline in proptest::prelude::any::<bool>(),
            defect in proptest::option::of((0usize..400, 0u8..3)),
            all_columns in proptest::prelude::any::<bool>(),
        ) {
            let kinds = [0, 1, 2, 0, 2];
            let mut lines = vec!["a,b,skip,c,s".to_string()];
            for row in &rows {
                let f: Vec<String> = row
                    .iter()
                    .zip(kinds)
                    .map(|(&p, k)| field(k, p))
                    .collect();
                lines.push(f.join(","));
            }
            if let Some((at, what)) = defect
                && lines.len() > 1
            {
                let at = 1 + at % (lines.len() - 1);
                match what {
                    0 => lines[at] = "1,2.5,x".to_string(),
                    1 => lines[at] += ",extra",
                    _ => lines[at] = "1,oops,x,3,y".to_string(),
                }
            }
            let eol = if crlf { "\r\n" } else { "\n" };
            let mut text = lines.join(eol);
            if final_newline {
                text += eol;
            }
            let projection: &[usize] = if all_columns { &[0, 1, 2, 3, 4] } else { &[0, 1, 3, 4] };
            let (got, want) = read_and_reference(&text, projection);
            proptest::prop_assert!(
                got == want,
                "{}; text:\n{}",
                first_difference(&got, &want),
                text
            );
        }
    }

    /// Where two readings part (a short message, not the whole tables).
    fn first_difference(got: &Option<Vec<Vec<Cell>>>, want: &Option<Vec<Vec<Cell>>>) -> String {
        match (got, want) {
            (Some(g), Some(w)) => {
                for (k, (a, b)) in g.iter().zip(w).enumerate() {
                    if a.len() != b.len() {
                        return format!("column {k}: {} rows read, {} expected", a.len(), b.len());
                    }
                    if let Some(r) = (0..a.len()).find(|&r| a[r] != b[r]) {
                        return format!(
                            "column {k}, row {r}: {:?} read, {:?} expected",
                            a[r], b[r]
                        );
                    }
                }
                "same".to_string()
            }
            (g, w) => format!("read ok: {}, expected ok: {}", g.is_some(), w.is_some()),
        }
    }

    /// (what [`read_file`] reads, what the reference reads) from `text` as a file, the
    /// columns `projection` of [`test_schema`]; `None` for a failure.
    #[allow(clippy::type_complexity)]
    fn read_and_reference(
        text: &str,
        projection: &[usize],
    ) -> (Option<Vec<Vec<Cell>>>, Option<Vec<Vec<Cell>>>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(&path, text).unwrap();
        let schema = test_schema();
        let got = read_file(
            &path,
            Arc::new(schema.clone()),
            Arc::new(projection.to_vec()),
        )
        .unwrap()
        .ok()
        .map(|(df, _)| cells(&df));
        (got, reference(text.as_bytes(), &schema, projection))
    }

    /// The corner cases, one by one, reading some and all columns: both quote-free chunked
    /// and quoted whole-file reads.
    #[test]
    fn variants_read_like_the_reference_parser() {
        let mut ok = 0;
        for projection in [&[0, 1, 3, 4][..], &[0, 1, 2, 3, 4]] {
            for (k, text) in variants().iter().enumerate() {
                let (got, want) = read_and_reference(text, projection);
                assert!(
                    got == want,
                    "variant {k}, columns {projection:?}: {}",
                    first_difference(&got, &want)
                );
                ok += usize::from(got.is_some());
            }
        }
        // and the variants are not all failures
        assert!(ok >= 20, "{ok} variants read");
    }

    /// A table for the sampled scan: ids grouped, frames rising within an id, positive
    /// widths; `defect` spoils it at line `at` (0-based data line).
    fn sampled_text(rows: &[(u8, u8, i64)], defect: Option<(usize, u8)>, crlf: bool) -> String {
        let mut lines = vec!["frame,id,w,x,note".to_string()];
        let (mut id, mut frame) = (1i64, 0i64);
        for &(gap, new_id, x) in rows {
            if new_id % 5 == 0 {
                id += 1 + i64::from(new_id % 3);
                frame = i64::from(gap) - 3;
            } else {
                frame += 1 + i64::from(gap % 2);
            }
            let w = 0.5 + (x.rem_euclid(7)) as f64;
            lines.push(format!("{frame},{id},{w},{}.5,{}", x, x / 3));
        }
        if let Some((at, what)) = defect
            && lines.len() > 1
        {
            let at = 1 + at % (lines.len() - 1);
            let mut f: Vec<String> = lines[at].split(',').map(str::to_string).collect();
            match what {
                0 => f[3] = "nan".into(),
                1 => f[3] = String::new(),
                2 => {
                    f.pop();
                }
                3 => f.push("9".into()),
                4 => f[2] = "0.00".into(),
                5 => f[2] = "-1".into(),
                6 => f[4] = "\"q\"".into(),
                7 => f[3] = "1.2.3".into(),
                8 => f[0] = "x".into(),
                9 => f = vec![String::new()],
                10 => f[1] = "0".into(),
                _ => f[0] = "-100000".into(),
            }
            lines[at] = f.join(",");
        }
        let eol = if crlf { "\r\n" } else { "\n" };
        lines.join(eol) + eol
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 200,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5A3),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// The sampled scan reads what the whole scan reads, restricted to the kept rows, with
        /// their file rows; it fails exactly where the whole scan fails, and falls back to the
        /// whole scan on a row that fails its checks (a non-positive width, a row out of
        /// order); the one defect it may miss is a malformed number in a row it skips.
        #[test]
        fn sampled_scan_is_the_whole_scan_restricted(
            rows in proptest::collection::vec(
                (0u8..6, 0u8..40, -5000i64..5000),
                0..300,
            ),
            defect in proptest::option::of((0usize..300, 0u8..12)),
            crlf in proptest::prelude::any::<bool>(),
            step in 1i64..6,
        ) {
            let text = sampled_text(&rows, defect, crlf);
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("t.csv");
            std::fs::write(&path, &text).unwrap();
            let cols = [int("frame"), int("id"), float("w"), float("x")];
            let sampling = Sampling { frame: "frame", id: "id", positive: &["w"], step };
            let whole = scan(&path, &cols);
            let sampled = scan_sampled(&path, &cols, &sampling);
            match (whole, sampled) {
                (Ok(w), Ok(s)) => {
                    proptest::prop_assert_eq!(s.lines, w.height());
                    let frames = w.column("frame").unwrap().i64().unwrap();
                    let kept: Vec<usize> = match &s.rows.0 {
                        Some(_) => (0..w.height())
                            .filter(|&r| frames.get(r).unwrap().rem_euclid(step) == 0)
                            .collect(),
                        None => (0..w.height()).collect(),
                    };
                    proptest::prop_assert_eq!(s.df.height(), kept.len());
                    for (r, &k) in kept.iter().enumerate() {
                        proptest::prop_assert_eq!(s.rows.line(r), k + 1);
                    }
                    if let Some(ids) = &s.ids {
                        let all = w.column("id").unwrap().i64().unwrap();
                        let want: Vec<(i64, u32)> = (0..w.height())
                            .filter(|&r| r == 0 || all.get(r) != all.get(r - 1))
                            .map(|r| (all.get(r).unwrap(), r as u32))
                            .collect();
                        proptest::prop_assert_eq!(ids, &want);
                    }
                    let idx = IdxCa::from_vec("i".into(), kept.iter().map(|&k| k as IdxSize).collect());
                    let want = w.take(&idx).unwrap();
                    proptest::prop_assert!(s.df.equals(&want), "{} vs {}", s.df, want);
                    if matches!(defect, Some((_, 4 | 5))) || s.df.height() == 0 {
                        proptest::prop_assert!(s.rows.0.is_none());
                    }
                }
                (Err(w), Err(s)) => proptest::prop_assert_eq!(w.to_string(), s.to_string()),
                (Err(w), Ok(s)) => {
                    let skipped = matches!(defect, Some((_, 7)));
                    proptest::prop_assert!(skipped && s.rows.0.is_some(), "{w}");
                }
                (Ok(_), Err(s)) => proptest::prop_assert!(false, "only the sampled scan fails: {s}"),
            }
        }
    }

    #[test]
    fn sampled_scan_reads_only_kept_rows() {
        let text = "frame,id,w,x,note\n0,1,2,1.5,a\n1,1,2,2.5,b\n2,1,2,3.5,c\n1,2,2,4.5,d\n";
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        // a note column of text falls back to the whole scan; without it, rows 1 and 3 kept
        std::fs::write(&path, text).unwrap();
        let cols = [int("frame"), int("id"), float("x")];
        let sampling = Sampling {
            frame: "frame",
            id: "id",
            positive: &["w"],
            step: 2,
        };
        let s = scan_sampled(&path, &cols, &sampling).unwrap();
        assert!(s.rows.0.is_none());
        assert_eq!((s.lines, s.df.height()), (4, 4));
        std::fs::write(
            &path,
            text.replace(",a", ",1")
                .replace(",b", ",2")
                .replace(",c", ",3")
                .replace(",d", ",4"),
        )
        .unwrap();
        let s = scan_sampled(&path, &cols, &sampling).unwrap();
        assert_eq!((s.lines, s.df.height()), (4, 2));
        assert_eq!((s.rows.line(0), s.rows.line(1)), (1, 3));
        assert_eq!(f64s(&s.df, "x"), vec![1.5, 3.5]);
    }

    #[test]
    fn chunks_end_at_line_ends() {
        let body: Vec<u8> = (0..5000)
            .flat_map(|i| format!("{i},1\n").into_bytes())
            .collect();
        let b = chunk_bounds(&body);
        assert!(b.len() > 3, "debug builds use small chunks");
        assert_eq!((b[0], *b.last().unwrap()), (0, body.len()));
        assert!(b[1..].iter().all(|&p| body[p - 1] == b'\n'));
        assert_eq!(chunk_bounds(b""), vec![0]);
    }
}
