"""Validation of MCAs on drives they were not trained on: ``evaluate`` (J per drive against zero
motion; ``python -m jaxmca.evaluate``)."""
