//! PNG encoding time and size at three `png` compression levels, on pictures shaped like the
//! three rlforge writes: a 900x540 curve chart, a 600x400 CartPole frame (RGB) and a
//! 416x470 value heatmap. The figures are quoted in `src/encode.rs`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rlforge_draw::{Canvas, INK, Pen, WHITE};

/// A curve chart: grid lines, tick labels, a translucent band and two wiggly lines.
fn chart() -> Canvas {
    let mut c = Canvas::new(900, 540, WHITE).unwrap();
    for i in 0..9 {
        let x = 80.0 + i as f32 * 100.0;
        c.fill_rect(x, 50.0, 1.0, 440.0, [228, 228, 228]);
        c.text(&format!("{}K", i * 20), x - 10.0, 500.0, 2, INK);
    }
    for i in 0..6 {
        let y = 490.0 - i as f32 * 80.0;
        c.fill_rect(80.0, y, 800.0, 1.0, [228, 228, 228]);
        c.text(&format!("{}", i * 100), 20.0, y - 7.0, 2, INK);
    }
    let f = |x: f32, k: f32| 300.0 - 150.0 * (x / 90.0 * k).sin() * (x / 800.0);
    let mut band: Vec<(f32, f32)> = (0..=200)
        .map(|i| (80.0 + i as f32 * 4.0, f(i as f32 * 4.0, 1.0) - 30.0))
        .collect();
    band.extend(
        (0..=200)
            .rev()
            .map(|i| (80.0 + i as f32 * 4.0, f(i as f32 * 4.0, 1.0) + 30.0)),
    );
    c.fill_polygon_alpha(&band, [31, 119, 180], 56);
    for (k, col) in [(1.0, [31, 119, 180]), (1.7, [255, 127, 14])] {
        let pts: Vec<(f32, f32)> = (0..=200)
            .map(|i| (80.0 + i as f32 * 4.0, f(i as f32 * 4.0, k)))
            .collect();
        c.polyline(&pts, Pen::new(col, 2.0).round());
    }
    c.text("CARTPOLE-V1 PPO", 380.0, 10.0, 2, INK);
    c
}

/// A CartPole frame: track, cart, tilted pole, axle.
fn frame() -> Canvas {
    let mut c = Canvas::new(600, 400, WHITE).unwrap();
    c.fill_rect(0.0, 299.0, 600.0, 1.0, [0, 0, 0]);
    c.fill_polygon(
        &[
            (305.0, 285.0),
            (355.0, 285.0),
            (355.0, 315.0),
            (305.0, 315.0),
        ],
        [0, 0, 0],
    );
    c.fill_polygon(
        &[
            (325.0, 292.0),
            (335.0, 292.0),
            (305.0, 170.0),
            (295.0, 172.0),
        ],
        [202, 152, 101],
    );
    c.fill_circle(330.5, 292.5, 5.5, [129, 132, 203]);
    c
}

/// A 4x3 value heatmap: coloured cells, labels and arrows, a colour bar.
fn heatmap() -> Canvas {
    let mut c = Canvas::new(416, 470, WHITE).unwrap();
    for r in 0..3 {
        for col in 0..4 {
            let (x, y) = (16.0 + col as f32 * 96.0, 44.0 + r as f32 * 96.0);
            let k = (r * 4 + col) as u8;
            c.fill_rect(
                x + 1.0,
                y + 1.0,
                94.0,
                94.0,
                [33 + 15 * k, 102 + 8 * k, 172],
            );
            c.text_centred("0.812", x + 48.0, y + 75.0, 2, INK);
            c.polyline(
                &[(x + 30.0, y + 38.0), (x + 60.0, y + 38.0)],
                Pen::new(INK, 4.4).round(),
            );
            c.fill_polygon(
                &[
                    (x + 68.0, y + 38.0),
                    (x + 54.0, y + 30.0),
                    (x + 54.0, y + 46.0),
                ],
                INK,
            );
        }
    }
    for i in 0..384 {
        c.fill_rect(
            16.0 + i as f32,
            350.0,
            1.0,
            14.0,
            [178, 24 + (i / 3) as u8, 43 + (i / 2) as u8],
        );
    }
    c
}

fn encode(c: &Canvas, rgb: bool, level: png::Compression) -> Vec<u8> {
    let (w, h) = (c.width(), c.height());
    let (data, color) = if rgb {
        (c.clone().into_rgb(), png::ColorType::Rgb)
    } else {
        (c.clone().into_rgba(), png::ColorType::Rgba)
    };
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(color);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(level);
    let mut writer = enc.write_header().unwrap();
    writer.write_image_data(&data).unwrap();
    writer.finish().unwrap();
    out
}

fn bench(cr: &mut Criterion) {
    let pictures = [
        ("chart", chart(), false),
        ("cartpole", frame(), true),
        ("heatmap", heatmap(), false),
    ];
    let levels = [
        ("fast", png::Compression::Fast),
        ("balanced", png::Compression::Balanced),
        ("high", png::Compression::High),
    ];
    let mut g = cr.benchmark_group("png");
    for (name, canvas, rgb) in &pictures {
        for (lname, level) in levels {
            eprintln!(
                "{name}/{lname}: {} bytes",
                encode(canvas, *rgb, level).len()
            );
            g.bench_with_input(BenchmarkId::new(*name, lname), &level, |b, &level| {
                b.iter(|| encode(canvas, *rgb, level))
            });
        }
        g.bench_function(BenchmarkId::new(*name, "draw"), |b| {
            b.iter(|| match *name {
                "chart" => chart(),
                "cartpole" => frame(),
                _ => heatmap(),
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
