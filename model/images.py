"""Real images that ship with scikit-image and scikit-learn, as greyscale uint8."""

import numpy as np

__all__ = ["TRAINING_IMAGES", "bundled_image", "training_images", "benchmark_frame", "to_grey",
           "load_image", "crop", "resize"]

# Natural images (photographs, micrographs, textures, scans) for learning fields.
TRAINING_IMAGES = ("camera", "astronaut", "coffee", "chelsea", "coins", "moon", "page",
                   "text", "brick", "grass", "gravel", "rocket", "hubble_deep_field",
                   "immunohistochemistry", "cell", "clock", "china", "flower")


def to_grey(image):
    """An RGB or grey image of any dtype as 8-bit grey."""
    image = np.asarray(image)
    if image.ndim == 3:
        from skimage.color import rgb2gray
        image = rgb2gray(image[..., :3])
    if image.dtype == np.uint8:
        return image
    if image.dtype == bool:
        return image.astype(np.uint8) * 255
    image = image.astype(np.float64)
    if image.max() > 1.0:
        image = image / 255.0
    return np.clip(np.round(image * 255), 0, 255).astype(np.uint8)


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


def load_image(name_or_path):
    """A bundled image by name, or an image file, as 8-bit grey."""
    if name_or_path in TRAINING_IMAGES:
        return bundled_image(name_or_path)
    from skimage.io import imread
    return to_grey(imread(name_or_path))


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
