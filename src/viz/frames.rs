//! Pictures for people: frames written as PNG, upscaled for viewing.
use crate::error::{Error, Result};
use crate::system::ImageSpec;
use std::path::Path;

/// Pixel `p` of a channel-first frame as RGB: grey for one channel, else
/// channels 0, 1, 2 as red, green, blue (a missing one black).
pub fn pixel_rgb(frame: &[u8], img: ImageSpec, p: usize) -> [u8; 3] {
    let plane = img.height * img.width;
    if img.channels == 1 {
        return [frame[p]; 3];
    }
    let ch = |c: usize| {
        if c < img.channels {
            frame[c * plane + p]
        } else {
            0
        }
    };
    [ch(0), ch(1), ch(2)]
}

/// Converts a channel-first frame to an upscaled interleaved image buffer
/// (grey for one channel, RGB for more: [`pixel_rgb`]).
pub fn upscale_hwc(frame: &[u8], img: ImageSpec, scale: usize) -> Vec<u8> {
    let (h, w) = (img.height, img.width);
    let mut out = Vec::with_capacity(h * w * 3 * scale * scale);
    for y in 0..h * scale {
        for x in 0..w * scale {
            let p = (y / scale) * w + x / scale;
            match img.channels {
                1 => out.push(frame[p]),
                _ => out.extend(pixel_rgb(frame, img, p)),
            }
        }
    }
    out
}

/// Writes a channel-first frame as a PNG, each pixel a `scale` x `scale`
/// block; atomically (temp file + rename).
pub fn save_frame_png(path: &Path, frame: &[u8], img: ImageSpec, scale: usize) -> Result<()> {
    if scale == 0 || scale > 64 {
        return Err(Error::invalid(
            "--scale",
            format!("{scale} is not in 1..=64"),
        ));
    }
    let buf = upscale_hwc(frame, img, scale);
    let (w, h) = ((img.width * scale) as u32, (img.height * scale) as u32);
    let color = if img.channels == 1 {
        image::ColorType::L8
    } else {
        image::ColorType::Rgb8
    };
    let mut png = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut png),
        &buf,
        w,
        h,
        color,
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::invalid("image", e.to_string()))?;
    crate::files::write_atomically(path, |f| f.write_all(&png))
}

/// Lays frames out in rows (each row a sequence), `gap` black pixels between
/// frames, each pixel upscaled `scale` times; returns an RGB image.
pub fn grid_image(
    rows: &[Vec<Vec<u8>>],
    img: ImageSpec,
    scale: usize,
    gap: usize,
) -> image::RgbImage {
    let cols = rows.iter().map(|r| r.len()).max().unwrap_or(0);
    let (fw, fh) = (img.width * scale, img.height * scale);
    let width = cols * fw + cols.saturating_sub(1) * gap;
    let height = rows.len() * fh + rows.len().saturating_sub(1) * gap;
    let mut out = image::RgbImage::new(width as u32, height as u32);
    // A dim grey separates frames, so a black frame is still visibly a frame.
    for p in out.pixels_mut() {
        *p = image::Rgb([40, 40, 40]);
    }
    for (ri, row) in rows.iter().enumerate() {
        for (ci, frame) in row.iter().enumerate() {
            let (x0, y0) = (ci * (fw + gap), ri * (fh + gap));
            for y in 0..fh {
                for x in 0..fw {
                    let p = (y / scale) * img.width + x / scale;
                    let px = pixel_rgb(frame, img, p);
                    out.put_pixel((x0 + x) as u32, (y0 + y) as u32, image::Rgb(px));
                }
            }
        }
    }
    out
}

/// Writes rows of frames as one PNG (atomically).
pub fn save_grid_png(
    path: &Path,
    rows: &[Vec<Vec<u8>>],
    img: ImageSpec,
    scale: usize,
) -> Result<()> {
    let im = grid_image(rows, img, scale, 2);
    let mut png = Vec::new();
    im.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| Error::invalid("image", e.to_string()))?;
    crate::files::write_atomically(path, |f| f.write_all(&png))
}

/// Writes an animated GIF: frame k shows column k of every row side by side
/// (e.g. truth | prediction), `delay_ms` per frame (atomically).
pub fn save_gif(
    path: &Path,
    rows: &[Vec<Vec<u8>>],
    img: ImageSpec,
    scale: usize,
    delay_ms: u32,
) -> Result<()> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let steps = rows.iter().map(|r| r.len()).min().unwrap_or(0);
    let mut bytes = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 10);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| Error::invalid("gif", e.to_string()))?;
        for k in 0..steps {
            let column: Vec<Vec<Vec<u8>>> = vec![rows.iter().map(|r| r[k].clone()).collect()];
            let rgb = grid_image(&column, img, scale, 2);
            let rgba = image::DynamicImage::ImageRgb8(rgb).to_rgba8();
            let frame = image::Frame::from_parts(
                rgba,
                0,
                0,
                image::Delay::from_numer_denom_ms(delay_ms, 1),
            );
            enc.encode_frame(frame)
                .map_err(|e| Error::invalid("gif", e.to_string()))?;
        }
    }
    crate::files::write_atomically(path, |f| f.write_all(&bytes))
}

/// Frame values in [0, 1] (any float) to u8, clamped.
pub fn to_u8(frame: &[f32]) -> Vec<u8> {
    frame
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect()
}
