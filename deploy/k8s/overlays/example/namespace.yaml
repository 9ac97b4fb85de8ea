apiVersion: v1
kind: Namespace
metadata:
  name: pco-example
  labels:
    app.kubernetes.io/part-of: pco
