# Detector defaults (doorlog train / detect); equal to the doorlog.detect.config dataclass defaults.
class_names: [door, handle, cabinet_door, refrigerator_door]
model:
  widths: [16, 24, 48, 96, 192]
  depths: [1, 1, 1, 1]
  head_width: 64
  strides: [8, 16, 32]
train:
  epochs: 60
  img_size: 320
  batch_size: 16
  val_fraction: 0.15
  lr: 0.002
  lr_final_ratio: 0.05
  weight_decay: 0.01
  warmup_epochs: 2.0
  ema_decay: 0.9998
  ema_tau: 1000.0
  mosaic: 1.0
  close_mosaic: 5
  scale: [0.5, 1.5]
  translate: 0.1
  flip_lr: 0.5
  hsv: [0.015, 0.7, 0.4]
  topk: 10
  center_radius: 2.5
  align_alpha: 0.5
  align_beta: 6.0
  target_iou_floor: 0.5
  box_gain: 7.5
  cls_gain: 0.5
  seed: 0
  threads: 1
infer: {img_size: 320, conf: 0.001, iou_nms: 0.6, max_det: 300}
