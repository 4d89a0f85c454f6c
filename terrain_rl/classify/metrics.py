"""Metrics of the classifier's evaluation: per-class precision, recall and F1, and hazard against passable."""

from __future__ import annotations

import numpy as np
from sklearn.metrics import confusion_matrix, precision_recall_fscore_support


def class_metrics(y_true, y_pred, labels) -> dict:
    """Per-class precision/recall/F1/support, macro-F1, accuracy and the confusion matrix over ``labels``."""
    y_true = np.asarray(y_true)
    y_pred = np.asarray(y_pred)
    labels = list(labels)
    precision, recall, f1, support = precision_recall_fscore_support(y_true, y_pred, labels=labels,
                                                                     zero_division=0)
    present = support > 0
    return {
        "labels": [str(v) for v in labels],
        "precision": precision.tolist(), "recall": recall.tolist(), "f1": f1.tolist(),
        "support": support.astype(int).tolist(),
        "macro_f1": float(f1[present].mean()) if present.any() else float("nan"),
        "accuracy": float(np.mean(y_true == y_pred)) if y_true.size else float("nan"),
        "confusion": confusion_matrix(y_true, y_pred, labels=labels).tolist(),
    }


def hazard_metrics(truth, predicted) -> dict:
    """Precision, recall and F1 of hazard (1) against passable (0); unknown predictions count as hazard."""
    truth = np.asarray(truth, dtype=bool)
    predicted = np.where(np.isfinite(predicted), predicted, 1.0).astype(bool)
    tp = int(np.count_nonzero(truth & predicted))
    fp = int(np.count_nonzero(~truth & predicted))
    fn = int(np.count_nonzero(truth & ~predicted))
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": precision, "recall": recall, "f1": f1, "tp": tp, "fp": fp, "fn": fn,
            "cells": int(truth.size), "hazards": int(truth.sum())}
