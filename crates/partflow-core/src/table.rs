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
        let _ = write!(s, "{i}");
        for c in cols {
            let _ = write!(s, ",{:?}", c[i]);
        }
        s.push('\n');
    }
    s
}

/// The same rows as [`csv_rows`], streamed into `w`: `row(i, values)` fills the `ncols`
/// values of row `i` (n rows).
pub fn write_rows<W: std::io::Write>(w: &mut W, n: usize, ncols: usize, row: impl Fn(usize, &mut [f64])) -> std::io::Result<()> {
    let mut vals = vec![0.0; ncols];
    let mut s = String::new();
    for i in 0..n {
        row(i, &mut vals);
        let _ = write!(s, "{i}");
        for v in &vals {
            let _ = write!(s, ",{v:?}");
        }
        s.push('\n');
        if s.len() > 1 << 16 {
            w.write_all(s.as_bytes())?;
            s.clear();
        }
    }
    w.write_all(s.as_bytes())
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
    }
}
