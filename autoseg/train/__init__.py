"""Train a thermal segmenter on autoseg's labels (the paper's application, Sec. V-E).

The paper trains an EfficientViT-B0 only on generated labels and tests it against ground truth.
This package does the same on any campaign run:

* :mod:`autoseg.train.splits`: the frames and label images of a run (generated labels) or of
  its campaign (ground truth), split train / val / test by trajectory;
* :mod:`autoseg.train.dataset`: a torch ``Dataset`` of them with the pipeline's thermal
  normalisation and augmentation (flips, random crops, scale);
* :mod:`autoseg.train.model`: timm's ``efficientvit_b0`` backbone with a light head, and its
  checkpoints (safetensors, with the class set and input settings as metadata);
* :mod:`autoseg.train.loop`: AdamW with a poly or cosine schedule, cross entropy ignoring 255,
  validation mIoU each epoch, the best checkpoint, test metrics per class set;
* :mod:`autoseg.train.scoring`: whole-frame predictions, confusion matrices per class set, the
  majority-class baseline;
* :mod:`autoseg.train.predict`: label new frames with a trained model (palette PNGs as the
  pipeline writes them).

torch and timm are imported by these modules, never by the rest of autoseg.
"""
