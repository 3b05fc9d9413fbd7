# expect: controller.gain
controller: {type: psd, gain: -5}
