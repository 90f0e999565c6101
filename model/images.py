"""Images as 8-bit grey: image files (read_image, the one reader of every
command) and the real images that ship with scikit-image and scikit-learn.

An image file is converted by the range its samples really have: 8 bits,
16 bits (PNG, TIFF), signed integers (TIFF), floats in 0..1, palette, grey
with alpha, RGB(A) and CMYK (JPEG); what cannot be converted so is refused
with the reason (a multi-page file, floats outside 0..1, a file that is no
image).
"""

from pathlib import Path

import numpy as np

__all__ = ["TRAINING_IMAGES", "ImageError", "bundled_image", "training_images",
           "benchmark_frame", "to_grey", "read_image", "load_image", "crop", "resize"]


class ImageError(ValueError):
    """An image file or array that cannot be read or converted to 8-bit grey."""


# Natural images (photographs, micrographs, textures, scans) for learning fields.
TRAINING_IMAGES = ("camera", "astronaut", "coffee", "chelsea", "coins", "moon", "page",
                   "text", "brick", "grass", "gravel", "rocket", "hubble_deep_field",
                   "immunohistochemistry", "cell", "clock", "china", "flower")


def _unit_range(image):
    """Samples as float64 in 0..1 by the range of their type: an unsigned or
    signed integer type's whole range (0..65535 for 16 bits, -32768..32767
    for signed 16 bits), floats as they are (they must lie in 0..1)."""
    if image.dtype == bool:
        return image.astype(np.float64)
    if np.issubdtype(image.dtype, np.integer):
        info = np.iinfo(image.dtype)
        return (image.astype(np.float64) - info.min) / (float(info.max) - info.min)
    if np.issubdtype(image.dtype, np.floating):
        if image.size and not np.isfinite(image).all():
            raise ImageError("the image has NaN or infinite samples")
        if image.size and (image.min() < 0 or image.max() > 1):
            raise ImageError(f"float samples {image.min():g}..{image.max():g}: allowed 0..1 "
                             f"(no grey scale is defined for other floats)")
        return image.astype(np.float64)
    raise ImageError(f"samples of type {image.dtype}: allowed integers, bool or floats")


def to_grey(image):
    """An image array as 8-bit grey: (H, W) grey, (H, W, 2) grey and alpha,
    (H, W, 3) RGB or (H, W, 4) RGBA (alpha dropped), its samples converted
    by the range of their type (_unit_range). ImageError for other shapes."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 2:
        image = image[..., 0]                            # grey and alpha
    if image.ndim == 3 and image.shape[2] in (3, 4):
        from skimage.color import rgb2gray
        rgb = image[..., :3]
        image = rgb2gray(rgb if rgb.dtype == np.uint8 else _unit_range(rgb))
    if image.ndim != 2:
        raise ImageError(f"an image of shape {image.shape}: allowed (H, W) grey or "
                         f"(H, W, 2/3/4) channels (grey and alpha, RGB, RGBA)")
    if image.dtype == np.uint8:
        return image
    return np.clip(np.round(_unit_range(image) * 255), 0, 255).astype(np.uint8)


def bundled_image(name):
    """One bundled image by name (scikit-image's data or scikit-learn's samples)."""
    if name in ("china", "flower"):
        from sklearn.datasets import load_sample_image
        return to_grey(load_sample_image(f"{name}.jpg"))
    import skimage.data
    if name not in TRAINING_IMAGES or not hasattr(skimage.data, name):
        raise ValueError(f"unknown image {name!r}: allowed {', '.join(TRAINING_IMAGES)}")
    return to_grey(getattr(skimage.data, name)())


def training_images(names=TRAINING_IMAGES):
    return [bundled_image(n) for n in names]


def benchmark_frame(height=512, width=640):
    """A real 640x512 (default) frame: the astronaut photograph resampled."""
    from skimage.transform import resize
    import skimage.data
    from skimage.color import rgb2gray
    grey = resize(rgb2gray(skimage.data.astronaut()), (height, width), anti_aliasing=True)
    return np.clip(np.round(grey * 255), 0, 255).astype(np.uint8)


def resize(image, shape):
    """An 8-bit grey image resampled to `shape` (rows, cols), anti-aliased when
    it shrinks; the image itself if it has that shape."""
    from skimage.transform import resize as _resize
    if tuple(shape) == image.shape:
        return image
    out = _resize(image, shape, anti_aliasing=shape[0] < image.shape[0], preserve_range=True)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def read_image(path):
    """An image file as 8-bit grey (to_grey), or ImageError (OSError for a
    file that cannot be opened) with the reason in one line, naming the file.

    Pillow identifies the file and its mode (a CMYK JPEG is converted to RGB
    by Pillow, a palette image is expanded); the samples themselves are
    decoded by scikit-image's reader (imageio, tifffile), which keeps their
    type (16-bit, signed). A file of several pages or frames is refused."""
    from PIL import Image, UnidentifiedImageError
    path = Path(path)
    if path.is_dir():
        raise ImageError(f"{path} is a folder: allowed an image file")
    if not path.is_file():
        raise OSError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise ImageError(f"{path}: the file is empty")
    try:
        with Image.open(path) as im:
            mode, pages = im.mode, getattr(im, "n_frames", 1)
            converted = None
            if pages == 1 and mode in ("CMYK", "YCbCr", "LAB", "HSV", "P", "PA"):
                converted = np.asarray(im.convert("RGBA" if mode in ("P", "PA") else "RGB"))
    except UnidentifiedImageError:
        mode, pages, converted = None, 1, None           # perhaps another reader's format
    except (OSError, ValueError, SyntaxError) as e:      # a damaged file of a known format
        raise ImageError(f"{path}: cannot decode the image ({e})") from None
    if pages > 1:
        raise ImageError(f"{path}: a file of {pages} pages or frames: allowed a single "
                         f"image (save the page you want on its own)")
    try:
        if converted is not None:
            return to_grey(converted)
        from skimage.io import imread
        image = imread(path)
    except ImageError as e:
        raise ImageError(f"{path}: {e}") from None
    except Exception as e:                     # the readers' errors are of many kinds
        if mode is None:
            raise ImageError(f"{path}: not an image file (allowed PNG, JPEG, TIFF, BMP, "
                             f"PGM/PPM)") from None
        reason = " ".join(str(e).split()) or type(e).__name__
        raise ImageError(f"{path}: a damaged or unsupported {mode} image ({reason})") from None
    try:
        return to_grey(image)
    except ImageError as e:
        raise ImageError(f"{path}: {e}") from None


def load_image(name_or_path):
    """An image file (read_image) or, if no such file exists, a bundled
    image by name (bundled_image), as 8-bit grey: a path that exists is a path."""
    if Path(name_or_path).exists() or name_or_path not in TRAINING_IMAGES:
        try:
            return read_image(name_or_path)
        except OSError:
            if Path(name_or_path).exists() or "/" in str(name_or_path) or \
                    Path(name_or_path).suffix:
                raise
            raise OSError(f"{name_or_path}: no such file, and no bundled image of that "
                          f"name (allowed {', '.join(TRAINING_IMAGES)})") from None
    return bundled_image(name_or_path)


def crop(image, size):
    """The centre `size` = (width, height) of an image; an image smaller than
    that is first resampled (aspect kept) to cover it."""
    w, h = size
    if w > image.shape[1] or h > image.shape[0]:
        from skimage.transform import resize
        scale = max(w / image.shape[1], h / image.shape[0])
        shape = (int(np.ceil(image.shape[0] * scale)), int(np.ceil(image.shape[1] * scale)))
        image = np.clip(np.round(resize(image, shape, anti_aliasing=True,
                                        preserve_range=True)), 0, 255).astype(np.uint8)
    top, left = (image.shape[0] - h) // 2, (image.shape[1] - w) // 2
    return image[top:top + h, left:left + w]
