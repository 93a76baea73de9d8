//! PNG heatmaps: valid PNGs of the announced size, colours where the layout says, the
//! same bytes for the same input, atomic writes, and errors for bad input.

use rlforge_mdp::MdpError;
use rlforge_mdp::grid::{self, GridWorld};
use rlforge_mdp::plot::{heatmap_layout, heatmap_png, heatmap_png_bytes};

/// Decodes a PNG into (width, height, RGBA bytes).
fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgba);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn pixel(img: &(u32, u32, Vec<u8>), x: u32, y: u32) -> [u8; 4] {
    let i = ((y * img.0 + x) * 4) as usize;
    [img.2[i], img.2[i + 1], img.2[i + 2], img.2[i + 3]]
}

/// A pixel near the top-right corner of cell (row, col), clear of labels and arrows.
fn corner(img: &(u32, u32, Vec<u8>), g: &GridWorld, row: usize, col: usize) -> [u8; 4] {
    let l = heatmap_layout(g);
    let (x, y) = l.cell_origin(row, col);
    pixel(img, x + l.cell - 4, y + 4)
}

fn rn() -> (GridWorld, Vec<f64>, Vec<Option<usize>>) {
    let g = grid::preset("russell-norvig-4x3").unwrap();
    let v = vec![
        0.812, 0.868, 0.918, 0.0, 0.762, -0.660, 0.0, 0.705, 0.655, 0.611, 0.388,
    ];
    let (u, r, l) = (Some(0), Some(1), Some(3));
    let pi = vec![r, r, r, None, u, u, None, u, l, l, l];
    (g, v, pi)
}

#[test]
fn heatmap_is_a_png_with_colours_where_the_layout_says() {
    let (g, v, pi) = rn();
    let bytes = heatmap_png_bytes(&g, &v, Some(&pi)).unwrap();
    let img = decode(&bytes);
    let layout = heatmap_layout(&g);
    assert_eq!((img.0, img.1), (layout.width, layout.height));
    assert_eq!(layout.cell, 96);
    assert!(img.2.chunks(4).all(|p| p[3] == 255), "every pixel opaque");
    // The wall at (1,1) is dark grey.
    assert_eq!(corner(&img, &g, 1, 1), [64, 64, 64, 255]);
    // (0,2) has the largest positive value: the deepest blue of the scale.
    assert_eq!(corner(&img, &g, 0, 2), [33, 102, 172, 255]);
    // (1,2) is negative: red dominates.
    let [r, gr, b, _] = corner(&img, &g, 1, 2);
    assert!(r > gr && r > b, "{r} {gr} {b}");
    // (2,3) is smaller and positive: a paler blue than (0,2).
    let [r, _, b, _] = corner(&img, &g, 2, 3);
    assert!(b > r && r > 33);
    // The arrow of (0,0) (right) crosses the cell's centre line in dark ink on mid blue.
    let (x, y) = layout.cell_origin(0, 0);
    let c = layout.cell;
    let on_arrow = pixel(&img, x + c / 2, y + (c as f32 * 0.4) as u32);
    assert!(on_arrow[0] < 60 || on_arrow[0] > 240, "{on_arrow:?}");
}

#[test]
fn same_input_same_bytes_and_policy_is_optional() {
    let (g, v, pi) = rn();
    let a = heatmap_png_bytes(&g, &v, Some(&pi)).unwrap();
    let b = heatmap_png_bytes(&g, &v, Some(&pi)).unwrap();
    assert_eq!(a, b);
    let without = heatmap_png_bytes(&g, &v, None).unwrap();
    assert_ne!(a, without);
    decode(&without);
}

#[test]
fn large_and_unnamed_grids_fit() {
    let mut text = String::from("---\n");
    for r in 0..40 {
        let row: String = (0..60)
            .map(|c| if (r, c) == (0, 0) { 'S' } else { '.' })
            .collect();
        text += &row;
        text.push('\n');
    }
    let g = GridWorld::parse(&text).unwrap();
    let v: Vec<f64> = (0..g.n_states()).map(|s| s as f64).collect();
    let img = decode(&heatmap_png_bytes(&g, &v, None).unwrap());
    let layout = heatmap_layout(&g);
    assert_eq!(layout.cell, 20);
    assert_eq!((img.0, img.1), (layout.width, layout.height));
    assert!(img.0 <= 1300 && img.1 <= 1300);
}

#[test]
fn heatmap_file_is_written_atomically() {
    let dir = std::env::temp_dir().join(format!("rlforge-grid-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("v.png");
    std::fs::write(&path, b"old contents").unwrap();
    let (g, v, pi) = rn();
    heatmap_png(&g, &v, Some(&pi), &path).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        heatmap_png_bytes(&g, &v, Some(&pi)).unwrap()
    );
    // Only the target is left: no temporary files.
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("v.png")]);
    // A missing directory is an I/O error naming the file.
    match heatmap_png(&g, &v, None, dir.join("missing/v.png")) {
        Err(MdpError::Io { path, .. }) => assert!(path.ends_with("v.png")),
        other => panic!("expected Io, got {other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_inputs_are_errors() {
    let (g, v, pi) = rn();
    assert!(matches!(
        heatmap_png_bytes(&g, &v[..3], None),
        Err(MdpError::ShapeMismatch { .. })
    ));
    assert!(matches!(
        heatmap_png_bytes(&g, &v, Some(&pi[..2])),
        Err(MdpError::ShapeMismatch { .. })
    ));
    let mut bad = pi.clone();
    bad[0] = Some(4);
    assert!(matches!(
        heatmap_png_bytes(&g, &v, Some(&bad)),
        Err(MdpError::ActionOutOfRange { action: 4, .. })
    ));
    // Non-finite values are drawn (grey / clamped), not an error.
    let mut odd = v.clone();
    odd[0] = f64::NAN;
    odd[1] = f64::INFINITY;
    decode(&heatmap_png_bytes(&g, &odd, Some(&pi)).unwrap());
}
