"""Door and handle detector: a small anchor-free one-stage CNN written for this project.

Modules: ``classes`` (canonical names), ``config`` (defaults, equal to ``configs/detector.yaml``),
``data`` (YOLO folders, split, augmentation), ``model``, ``assign`` + ``loss`` (task-aligned
assignment), ``train``, ``infer`` (pre/post-processing, NMS), ``evaluate`` (VOC / COCO mAP),
``export`` (ONNX), ``darknet`` (the thesis's YOLOv3 through OpenCV DNN).
"""
