# Fully connected actor and critic networks.
name: mlp
hidden: [256, 256]
activation: relu
