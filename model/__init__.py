"""The bit-exact golden model of brfcore (docs/spec.md)."""

from .binarize import patch_codes
from .classify import QuantizedClassifier, Training, train_classifier
from .dictionary import Dictionary, DictionaryError, default_dictionary
from .extract import ActivationTable, extract_pfv, extract_pfv_packed, unpack_pfv
from .learn import learn_dictionary
from .pool import IntegralVolume, RequestError, check_requests, pool_features

__all__ = ["patch_codes", "QuantizedClassifier", "Training", "train_classifier",
           "Dictionary", "DictionaryError", "default_dictionary", "ActivationTable",
           "extract_pfv", "extract_pfv_packed", "unpack_pfv", "learn_dictionary",
           "IntegralVolume", "RequestError", "check_requests", "pool_features"]
