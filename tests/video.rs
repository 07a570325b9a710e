//! Rollout GIFs: write, decode back with the `gif` crate, and the error cases.

use olx::core::env::CameraFrame;
use olx::video::{encode_gif, palette_index, write_gif, GifWriter, RgbView, VideoError, PALETTE};

/// A `w` x `h` frame: left half `left`, right half `right`, and pixel (0, 0) `corner`.
fn frame(w: u32, h: u32, left: [u8; 3], right: [u8; 3], corner: [u8; 3]) -> CameraFrame {
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for _y in 0..h {
        for x in 0..w {
            rgb.extend_from_slice(if x < w / 2 { &left } else { &right });
        }
    }
    rgb[..3].copy_from_slice(&corner);
    CameraFrame {
        camera: "test".into(),
        width: w,
        height: h,
        rgb,
    }
}

struct Decoded {
    width: u16,
    height: u16,
    /// RGBA frames.
    frames: Vec<Vec<u8>>,
    delays: Vec<u16>,
    infinite: bool,
}

fn decode(bytes: &[u8]) -> Decoded {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(bytes).unwrap();
    let (width, height) = (dec.width(), dec.height());
    let mut frames = Vec::new();
    let mut delays = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height, f.left, f.top), (width, height, 0, 0));
        frames.push(f.buffer.to_vec());
        delays.push(f.delay);
    }
    let infinite = dec.repeat() == gif::Repeat::Infinite;
    Decoded {
        width,
        height,
        frames,
        delays,
        infinite,
    }
}

fn pixel(d: &Decoded, frame: usize, x: usize, y: usize) -> [u8; 3] {
    let i = (y * d.width as usize + x) * 4;
    let p = &d.frames[frame][i..i + 3];
    [p[0], p[1], p[2]]
}

#[test]
fn gif_round_trip_keeps_frames_size_and_colours() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rollout.gif");
    let (w, h) = (10, 6);
    let red = [255, 0, 0];
    let blue = [0, 0, 255];
    let grey = [128, 128, 128];
    let orange = [217, 89, 64]; // not in the palette
    let frames = vec![
        frame(w, h, red, blue, grey),
        frame(w, h, blue, red, grey),
        frame(w, h, orange, grey, red),
    ];
    write_gif(&path, &frames, 3.0).unwrap();
    let d = decode(&std::fs::read(&path).unwrap());
    assert_eq!((d.width, d.height), (w as u16, h as u16));
    assert_eq!(d.frames.len(), 3);
    assert!(d.infinite, "the GIF should loop");
    // 3 fps: delays of 33/34/33 cs add up to exactly one second.
    assert_eq!(d.delays.iter().map(|&x| x as u32).sum::<u32>(), 100);
    assert!(
        d.delays.iter().all(|&x| x == 33 || x == 34),
        "{:?}",
        d.delays
    );
    // Palette colours come back exactly, rows and columns in place.
    assert_eq!(pixel(&d, 0, 1, 0), red);
    assert_eq!(pixel(&d, 0, w as usize - 1, h as usize - 1), blue);
    assert_eq!(pixel(&d, 1, 1, 3), blue);
    assert_eq!(pixel(&d, 1, 8, 3), red);
    assert_eq!(pixel(&d, 2, 0, 0), red);
    // Other colours come back as their nearest palette colour, within half a cube cell's
    // diagonal.
    let g = pixel(&d, 0, 0, 0);
    assert!(
        g.iter().all(|&c| c.abs_diff(128) <= 4),
        "grey came back {g:?}"
    );
    let o = pixel(&d, 2, 2, 2);
    let i = palette_index(orange) as usize;
    assert_eq!(o, [PALETTE[3 * i], PALETTE[3 * i + 1], PALETTE[3 * i + 2]]);
    let err2: u32 = o
        .iter()
        .zip(orange)
        .map(|(a, b)| u32::from(a.abs_diff(b)).pow(2))
        .sum();
    assert!(err2 <= 1950, "{o:?} is {err2} (squared) from {orange:?}");
    // No temporary file is left beside the GIF.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("rollout.gif")]);
}

#[test]
fn streaming_writer_matches_the_batch_encoder() {
    let a = frame(8, 8, [0, 255, 0], [255, 255, 255], [0, 0, 0]);
    let b = frame(8, 8, [255, 255, 255], [0, 255, 0], [0, 0, 0]);
    let mut w = GifWriter::new(8, 8, 10.0).unwrap();
    w.push(&a).unwrap();
    w.push(&b).unwrap();
    assert_eq!(w.frames(), 2);
    let streamed = w.into_bytes().unwrap();
    assert_eq!(streamed, encode_gif(&[&a, &b], 10.0).unwrap());
    let d = decode(&streamed);
    assert_eq!(d.delays, vec![10, 10]);
    // Raw buffers work the same as camera frames.
    let views = [RgbView::new(8, 8, &a.rgb), RgbView::new(8, 8, &b.rgb)];
    assert_eq!(encode_gif(&views, 10.0).unwrap(), streamed);
}

#[test]
fn bad_frame_lists_are_errors_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.gif");
    let none: Vec<CameraFrame> = Vec::new();
    assert!(matches!(
        write_gif(&path, &none, 10.0),
        Err(VideoError::NoFrames)
    ));
    let a = frame(8, 6, [1, 2, 3], [4, 5, 6], [7, 8, 9]);
    let b = frame(6, 8, [1, 2, 3], [4, 5, 6], [7, 8, 9]);
    match write_gif(&path, &[a.clone(), a.clone(), b], 10.0) {
        Err(VideoError::SizeMismatch {
            index,
            width,
            height,
            video_width,
            video_height,
        }) => assert_eq!(
            (index, width, height, video_width, video_height),
            (2, 6, 8, 8, 6)
        ),
        other => panic!("expected SizeMismatch, got {other:?}"),
    }
    let mut short = a.clone();
    short.rgb.pop();
    match write_gif(&path, &[short], 10.0) {
        Err(VideoError::BufferLength { expected, got, .. }) => {
            assert_eq!((expected, got), (8 * 6 * 3, 8 * 6 * 3 - 1))
        }
        other => panic!("expected BufferLength, got {other:?}"),
    }
    assert!(matches!(
        write_gif(&path, std::slice::from_ref(&a), 0.0),
        Err(VideoError::InvalidFps { .. })
    ));
    assert!(!path.exists());
    // A missing directory is a write error naming the path; nothing appears.
    let missing = dir.path().join("no/such/dir/x.gif");
    match write_gif(&missing, &[a], 10.0) {
        Err(VideoError::Write { path, .. }) => assert_eq!(path, missing),
        other => panic!("expected Write, got {other:?}"),
    }
    // An empty writer cannot be finished.
    assert!(matches!(
        GifWriter::new(4, 4, 10.0).unwrap().into_bytes(),
        Err(VideoError::NoFrames)
    ));
}
