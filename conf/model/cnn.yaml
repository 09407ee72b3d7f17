# A conv encoder for env.obs=pixels (SAC-AE / DrQ sized: 4 3x3 convs of 32 channels, stride 2 then 1,
# Linear to 50 features, LayerNorm, tanh), shared by actor and critic and trained by the critic; the
# actor and critic heads are MLPs of `hidden` on its features (DrQ: 1024, 1024).
name: cnn
hidden: [1024, 1024]
activation: relu
conv_layers: 4
conv_channels: 32
encoder_features: 50
