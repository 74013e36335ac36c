//! Plain-text tables: rows of numbers as CSV, each float written in its shortest form that
//! reads back to the same bits.
use std::fmt::Write;

/// `index,c0,c1,...` for every row `i` of the equal-length columns `cols`, one line each
/// (`\n`-terminated). Floats use Rust's shortest round-trip form (`0.25`, `1e-7`, `NaN`).
pub fn csv_rows(cols: &[&[f64]]) -> String {
    let n = cols.first().map_or(0, |c| c.len());
    assert!(cols.iter().all(|c| c.len() == n), "columns of unequal length");
    let mut s = String::with_capacity(n * (4 + 20 * cols.len()));
    for i in 0..n {
        push_row(&mut s, i as u64, cols.iter().map(|c| c[i]), "");
    }
    s
}

/// Appends the line `i,v0,v1,...[,label]` (floats in their shortest round-trip form; no
/// label column when `label` is empty).
fn push_row(s: &mut String, i: u64, values: impl Iterator<Item = f64>, label: &str) {
    let _ = write!(s, "{i}");
    for v in values {
        let _ = write!(s, ",{v:?}");
    }
    if !label.is_empty() {
        s.push(',');
        s.push_str(label);
    }
    s.push('\n');
}

/// Rows formatted per task (~100 bytes each).
const CHUNK: usize = 8192;

/// The same rows as [`csv_rows`], streamed into `w`: `row(i, values)` fills the `ncols`
/// values of row `i` (n rows). Batches of rows are formatted in parallel (a float takes
/// ~60 ns to format) and written in order; at most one batch is held in memory.
pub fn write_rows<W: std::io::Write + Send>(
    w: &mut W,
    n: usize,
    ncols: usize,
    row: impl Fn(usize, &mut [f64]) + Sync + Send,
) -> std::io::Result<()> {
    // with the pool's workers as a team: each batch starts at once on every core instead of
    // waking sleeping workers (4 batches of 4 chunks at 125,000 rows on 2 threads)
    crate::par::on_worker(|| write_batches(w, n, ncols, &|i| i as u64, &row, &|_| ""))
}

/// [`write_rows`] with a last text column `label(i)` (which must hold no comma or newline).
pub fn write_labelled_rows<'a, W: std::io::Write + Send>(
    w: &mut W,
    n: usize,
    ncols: usize,
    row: impl Fn(usize, &mut [f64]) + Sync + Send,
    label: impl Fn(usize) -> &'a str + Sync + Send,
) -> std::io::Result<()> {
    crate::par::on_worker(|| write_batches(w, n, ncols, &|i| i as u64, &row, &label))
}

/// [`write_labelled_rows`] with row `i`'s first column `id(i)` instead of `i` (and no label
/// where `label` gives "").
pub fn write_rows_by_id<'a, W: std::io::Write + Send>(
    w: &mut W,
    n: usize,
    ncols: usize,
    id: impl Fn(usize) -> u64 + Sync + Send,
    row: impl Fn(usize, &mut [f64]) + Sync + Send,
    label: impl Fn(usize) -> &'a str + Sync + Send,
) -> std::io::Result<()> {
    crate::par::on_worker(|| write_batches(w, n, ncols, &id, &row, &label))
}

/// final.csv: a header line, then one row per particle of the fields [`crate::state::FIELDS`]
/// marks as outputs (those of a physics when `physics` has it on), in their order: `id` first (the row's key), the float fields' columns,
/// and `material` last, by name from `names` (left out without names).
pub fn write_state<W: std::io::Write + Send>(
    w: &mut W,
    st: &crate::state::State,
    physics: u8,
    names: Option<&[String]>,
) -> std::io::Result<()> {
    use crate::state::{Col, FIELDS, OUTPUT};
    let out: Vec<_> = FIELDS.iter().filter(|f| f.has(OUTPUT) && f.held(physics)).collect();
    let mut header: Vec<&str> = Vec::new();
    let mut floats: Vec<(Col, usize)> = Vec::new();
    for f in &out {
        match f.name {
            "id" => header.push("id"),
            "material" => {}
            _ => {
                header.extend_from_slice(f.columns);
                floats.push((st.column(f.name).expect("a declared field"), f.width));
            }
        }
    }
    if names.is_some() {
        header.push("material");
    }
    writeln!(w, "{}", header.join(","))?;
    let ncols = floats.iter().map(|c| c.1).sum();
    let row = |i: usize, v: &mut [f64]| {
        let mut at = 0;
        for (c, width) in &floats {
            c.floats(i, &mut v[at..at + width]);
            at += width;
        }
    };
    let (id, material) = (&st.id, &st.material);
    let label = |i: usize| names.map_or("", |n| n[material[i] as usize].as_str());
    write_rows_by_id(w, st.len(), ncols, |i| id[i], row, label)
}

fn write_batches<'a, W: std::io::Write>(
    w: &mut W,
    n: usize,
    ncols: usize,
    id: &(impl Fn(usize) -> u64 + Sync),
    row: &(impl Fn(usize, &mut [f64]) + Sync),
    label: &(impl Fn(usize) -> &'a str + Sync),
) -> std::io::Result<()> {
    let format = |k: usize| -> String {
        let mut vals = vec![0.0; ncols];
        let mut s = String::with_capacity(CHUNK * (8 + 20 * ncols));
        for i in k * CHUNK..((k + 1) * CHUNK).min(n) {
            row(i, &mut vals);
            push_row(&mut s, id(i), vals.iter().copied(), label(i));
        }
        s
    };
    let chunks = n.div_ceil(CHUNK);
    let per_batch = 2 * crate::par::threads();
    let mut batch: Vec<String> = Vec::new();
    for first in (0..chunks).step_by(per_batch) {
        let count = per_batch.min(chunks - first);
        batch.resize(count, String::new());
        crate::par::fill_blocks(&mut batch, 64 * ncols * (count * CHUNK).min(n - first * CHUNK), |k| format(first + k));
        for s in &batch {
            w.write_all(s.as_bytes())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_read_back_bit_for_bit() {
        let a = [0.1, -0.0, 1e-7, 123456789.123, f64::MIN_POSITIVE, 1e300, 2.0 / 3.0];
        let b = [1.0, 2.5, -3e20, 0.0, 5e-324, -1e-300, 7.0];
        let s = csv_rows(&[&a, &b]);
        for (i, line) in s.lines().enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f[0], i.to_string());
            assert_eq!(f[1].parse::<f64>().unwrap().to_bits(), a[i].to_bits(), "{}", f[1]);
            assert_eq!(f[2].parse::<f64>().unwrap().to_bits(), b[i].to_bits(), "{}", f[2]);
        }
        assert_eq!(s.lines().next().unwrap(), "0,0.1,1.0");
        let mut streamed = Vec::new();
        write_rows(&mut streamed, a.len(), 2, |i, v| v.copy_from_slice(&[a[i], b[i]])).unwrap();
        assert_eq!(streamed, s.as_bytes());
        // several batches of chunks, in order
        let m = 5 * CHUNK + 17;
        let x: Vec<f64> = (0..m).map(|i| i as f64 / 7.0).collect();
        let mut streamed = Vec::new();
        write_rows(&mut streamed, m, 1, |i, v| v[0] = x[i]).unwrap();
        assert_eq!(streamed, csv_rows(&[&x]).as_bytes());
    }
}
