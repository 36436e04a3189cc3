"""Real pedestrian data: the ETH / UCY obsmat loader and its download command."""
