//! A small PNG line plot (Figure 2 of the paper: nMSE against rank), drawn
//! into an RGB buffer with a built-in 5×7 font and encoded with the `png` crate.

const W: usize = 640;
const H: usize = 420;
const LEFT: usize = 72;
const RIGHT: usize = 24;
const TOP: usize = 40;
const BOTTOM: usize = 56;

struct Canvas {
    px: Vec<u8>,
}

impl Canvas {
    fn new() -> Canvas {
        Canvas { px: vec![255; W * H * 3] }
    }
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < W && (y as usize) < H {
            let i = (y as usize * W + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn rect(&mut self, x0: i64, y0: i64, w: i64, h: i64, c: [u8; 3]) {
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                self.set(x, y, c);
            }
        }
    }
    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3], thick: i64) {
        let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            self.rect(x.round() as i64 - thick / 2, y.round() as i64 - thick / 2, thick, thick, c);
        }
    }
    fn text(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
        for (k, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (1 << (4 - col)) != 0 {
                        self.rect(x + k as i64 * 12 + col * 2, y + row as i64 * 2, 2, 2, c);
                    }
                }
            }
        }
    }
}

/// Width of `s` in pixels at the font scale used.
fn text_width(s: &str) -> i64 {
    s.chars().count() as i64 * 12
}

fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        '%' => [24, 25, 2, 4, 8, 19, 3],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        'A' => [14, 17, 17, 31, 17, 17, 17],
        'C' => [14, 17, 16, 16, 16, 17, 14],
        'E' => [31, 16, 16, 30, 16, 16, 31],
        'F' => [31, 16, 16, 30, 16, 16, 16],
        'K' => [17, 18, 20, 24, 20, 18, 17],
        'M' => [17, 27, 21, 21, 17, 17, 17],
        'N' => [17, 17, 25, 21, 19, 17, 17],
        'P' => [30, 17, 17, 30, 16, 16, 16],
        'R' => [30, 17, 17, 30, 20, 18, 17],
        'S' => [15, 16, 16, 14, 1, 1, 30],
        'T' => [31, 4, 4, 4, 4, 4, 4],
        'U' => [17, 17, 17, 17, 17, 17, 14],
        _ => [0; 7],
    }
}

fn tick_label(v: f64) -> String {
    if v == 0.0 {
        "0".to_string()
    } else if (v - v.round()).abs() < 1e-9 && v.abs() >= 1.0 {
        format!("{}", v.round() as i64)
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A "nice" step for about `n` ticks over `span`.
fn nice_step(span: f64, n: f64) -> f64 {
    let raw = (span / n).max(1e-12);
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.0 {
        2.0
    } else if m < 7.0 {
        5.0
    } else {
        10.0
    }
}

/// Draws the series (label, RGB colour, points) and returns PNG bytes.
/// Labels use digits, '.', '%', '-' and the capitals A C E F K M N P R S T U.
/// One series: label, RGB colour, (x, y) points.
pub type Series<'a> = (&'a str, [u8; 3], &'a [(f64, f64)]);

pub fn line_plot(series: &[Series], xlabel: &str, ylabel: &str) -> Vec<u8> {
    let mut cv = Canvas::new();
    let pts = series.iter().flat_map(|s| s.2.iter());
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        if y.is_finite() {
            y1 = y1.max(y);
        }
    }
    if !x0.is_finite() {
        x0 = 0.0;
        x1 = 1.0;
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let ystep = nice_step(y1.max(1e-3), 5.0);
    let ytop = (y1 / ystep).ceil().max(1.0) * ystep;
    let pw = (W - LEFT - RIGHT) as f64;
    let ph = (H - TOP - BOTTOM) as f64;
    let sx = |x: f64| LEFT as f64 + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| TOP as f64 + ph - y / ytop * ph;
    let grey = [200, 200, 200];
    let black = [0, 0, 0];
    // grid and y ticks
    let mut y = 0.0;
    while y <= ytop + 1e-9 {
        cv.line((LEFT as f64, sy(y)), ((W - RIGHT) as f64, sy(y)), grey, 1);
        let l = tick_label(y);
        cv.text(LEFT as i64 - 8 - text_width(&l), sy(y) as i64 - 7, &l, black);
        y += ystep;
    }
    // x ticks at the data's x values
    let mut xs: Vec<f64> = series.iter().flat_map(|s| s.2.iter().map(|p| p.0)).collect();
    xs.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    xs.dedup();
    for &x in &xs {
        cv.line((sx(x), (H - BOTTOM) as f64), (sx(x), (H - BOTTOM + 6) as f64), black, 2);
        let l = tick_label(x);
        cv.text(sx(x) as i64 - text_width(&l) / 2, (H - BOTTOM + 10) as i64, &l, black);
    }
    // axes
    cv.line((LEFT as f64, TOP as f64), (LEFT as f64, (H - BOTTOM) as f64), black, 2);
    cv.line((LEFT as f64, (H - BOTTOM) as f64), ((W - RIGHT) as f64, (H - BOTTOM) as f64), black, 2);
    cv.text((W as i64 - text_width(xlabel)) / 2, (H - 22) as i64, xlabel, black);
    cv.text(8, 6, ylabel, black);
    // series
    for (k, (label, c, p)) in series.iter().enumerate() {
        let good: Vec<(f64, f64)> = p.iter().copied().filter(|q| q.1.is_finite()).collect();
        for w in good.windows(2) {
            cv.line((sx(w[0].0), sy(w[0].1)), (sx(w[1].0), sy(w[1].1)), *c, 3);
        }
        for &(x, y) in &good {
            cv.rect(sx(x) as i64 - 4, sy(y) as i64 - 4, 9, 9, *c);
        }
        let lx = W as i64 - RIGHT as i64 - 150;
        let ly = TOP as i64 + 8 + k as i64 * 22;
        cv.rect(lx, ly + 2, 14, 10, *c);
        cv.text(lx + 20, ly, label, black);
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, W as u32, H as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().expect("in-memory PNG header");
        wr.write_image_data(&cv.px).expect("in-memory PNG data");
    }
    out
}
