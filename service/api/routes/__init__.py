"""One router per resource; each route turns HTTP into a service call and back."""
