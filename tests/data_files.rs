//! SARCOS-layout data files: the real SARCOS sample and bad inputs.

use harness::data::{locate_sarcos, Dataset};

use crate::common::*;

const FIRST_ROW: &str = "0.019478,-0.134218,0.027439,1.516401,0.300936,0.058259,0.150134,-0.266791,-0.237134,-0.091272,1.549958,-0.006883,0.012774,-1.930253,13.439378,-8.935911,14.242047,13.52024,11.695956,1.210212,-22.119289,50.292652,-36.971897,20.93717,47.821712,-0.424812,-0.907553,8.090739";

#[test]
fn the_real_sarcos_sample_loads_from_mat_and_csv_identically() {
    let dir = sarcos_dir();
    let mat = Dataset::from_path(&dir.join("sarcos_inv_test.mat")).unwrap();
    let csv = Dataset::from_path(&dir.join("sarcos_inv_test.csv")).unwrap();
    assert_eq!(mat.len(), 4449);
    assert_eq!(mat, csv, "the .mat and the CSV copy must agree bit for bit");
    let first: Vec<f64> = FIRST_ROW.split(',').map(|v| v.parse().unwrap()).collect();
    let row: Vec<f64> = (0..28).map(|c| mat.column_value(0, c)).collect();
    assert_eq!(row, first);
    // torque std of joint 1 as documented (20.35 N m)
    let s = mat.column_std();
    assert!((s[21] - 20.35).abs() < 0.01, "{}", s[21]);
}

#[test]
fn the_sarcos_file_is_found_in_a_directory() {
    let dir = sarcos_dir();
    let p = locate_sarcos(Some(&dir), None).unwrap().unwrap();
    assert!(p.ends_with("sarcos_inv_test.mat"), "{}", p.display());
    let e = locate_sarcos(Some(&dir.join("missing.mat")), None).unwrap_err().to_string();
    assert!(e.contains("missing.mat") && e.contains("HARNESS_SARCOS"), "{e}");
}

#[test]
fn bad_data_files_are_errors_naming_file_and_row() {
    let d = tempdir();
    let w = |name: &str, text: &str| {
        let p = d.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let row = FIRST_ROW;
    let p = w("cols.csv", &format!("{row}\n{row},1.0\n"));
    let e = Dataset::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("row 2") && e.contains("expected 28 columns, got 29") && e.contains("cols.csv"), "{e}");
    let p = w("text.csv", &format!("{row}\n{row}\n{}\n", row.replacen("13.439378", "abc", 1)));
    let e = Dataset::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("row 3") && e.contains("column 15") && e.contains("'abc'"), "{e}");
    let p = w("nan.csv", &row.replacen("0.019478", "NaN", 1));
    let e = Dataset::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("row 1") && e.contains("not finite"), "{e}");
    let p = w("empty.csv", "");
    let e = Dataset::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("empty") && e.contains("empty.csv"), "{e}");
}

#[test]
fn bad_mat_files_are_errors() {
    let d = tempdir();
    let full = std::fs::read(sarcos_dir().join("sarcos_inv_test.mat")).unwrap();
    for (name, bytes) in [
        ("truncated.mat", full[..full.len() / 2].to_vec()),
        ("header_only.mat", full[..128].to_vec()),
        ("not_mat.mat", b"hello, this is not a MAT file at all".repeat(10)),
        ("empty.mat", Vec::new()),
    ] {
        let p = d.path().join(name);
        std::fs::write(&p, &bytes).unwrap();
        let e = Dataset::from_path(&p).unwrap_err().to_string();
        assert!(e.contains(name), "{name}: {e}");
    }
}
