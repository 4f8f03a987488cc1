# ONNX export (DVC stage `export`).
nets: [alexnet, vgg]
opset: 17
parity_tol: 1.0e-4   # max abs difference (m, rad), ONNX Runtime vs a float64 torch run, on n_check test
                     # scans: an export bug shows as 1e-2 and more; float32 itself gave 4.5e-5 for the
                     # laptop VGG, whose relative input resolves the millimetres (0.05 mm, harmless)
n_check: 4000        # test scans for the parity check, the accuracy check, the detection noise and the latency
noise_ranges: [0, 2, 4, 6, 8, 10.5]   # m: bins of the card's detection noise per range (detection_sigma_polar)
int8: true           # also write exports/<net>.int8.onnx (static int8, QDQ) and measure its cost
n_calibration: 512   # validation scans that calibrate the int8 activations
