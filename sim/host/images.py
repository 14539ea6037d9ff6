"""PNG output: single frames, the labelled four-panel figure and grids of
panels."""

import numpy as np


__all__ = ["save_png", "figure", "grid"]


def _image(rgb, scale):
    from PIL import Image
    if isinstance(scale, bool) or not isinstance(scale, int) or scale < 1:
        raise ValueError(f"scale must be a positive integer, not {scale!r}")
    rgb = np.asarray(rgb, dtype=np.uint8)
    img = Image.fromarray(rgb, "RGB")
    if scale > 1:
        img = img.resize((img.width * scale, img.height * scale), Image.NEAREST)
    return img


def save_png(rgb, path, *, scale=1):
    """Write an (H, W, 3) uint8 frame as PNG, each pixel ``scale`` x ``scale``."""
    _image(rgb, scale).save(path, format="PNG")


def figure(panels, path, *, title=None, min_width=256):
    """Panels side by side, each over its label: ``[(label, rgb), ...]``.

    Small frames are enlarged by a whole factor (nearest neighbour) so that
    each panel is at least ``min_width`` pixels wide.
    """
    from PIL import Image, ImageDraw, ImageFont
    font = ImageFont.load_default()
    images = []
    for _, rgb in panels:
        width = np.asarray(rgb).shape[1]
        images.append(_image(rgb, max(1, -(-min_width // width))))
    pad, label_h = 8, 18
    title_h = label_h if title else 0
    width = sum(im.width for im in images) + pad * (len(images) + 1)
    height = max(im.height for im in images) + label_h + title_h + 2 * pad
    canvas = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    if title:
        draw.text((pad, pad // 2), title, fill=(0, 0, 0), font=font)
    x = pad
    for (label, _), im in zip(panels, images):
        canvas.paste(im, (x, pad + title_h))
        draw.text((x, pad + title_h + im.height + 3), label, fill=(0, 0, 0), font=font)
        x += im.width + pad
    canvas.save(path, format="PNG")


def grid(rows, path, *, scale=1, title=None):
    """Rows of panels, each row over its label and each panel over its own:
    ``[(row_label, [(label, rgb), ...]), ...]``, every panel ``scale``
    times its size (nearest neighbour)."""
    from PIL import Image, ImageDraw, ImageFont
    font = ImageFont.load_default()
    pad, label_h = 8, 14
    images = [[_image(rgb, scale) for _, rgb in panels] for _, panels in rows]
    cell_w = max(im.width for row in images for im in row)
    cell_h = max(im.height for row in images for im in row)
    columns = max(len(row) for row in images)
    title_h = label_h if title else 0
    row_h = label_h + cell_h + label_h + pad
    width = pad + columns * (cell_w + pad)
    height = pad + title_h + len(rows) * row_h
    canvas = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    if title:
        draw.text((pad, pad // 2), title, fill=(0, 0, 0), font=font)
    y = pad + title_h
    for (row_label, panels), row in zip(rows, images):
        draw.text((pad, y), row_label, fill=(0, 0, 0), font=font)
        for k, ((label, _), im) in enumerate(zip(panels, row)):
            x = pad + k * (cell_w + pad)
            canvas.paste(im, (x, y + label_h))
            draw.text((x, y + label_h + im.height + 2), label, fill=(0, 0, 0), font=font)
        y += row_h
    canvas.save(path, format="PNG")
