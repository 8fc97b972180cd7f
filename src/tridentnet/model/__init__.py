"""The TridentNet CVAE: configuration, encoders, the model and its loss."""
