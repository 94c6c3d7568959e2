# Optional: one --bank-dir shared by every replica (needs a ReadWriteMany
# storage class, e.g. NFS or CephFS). A style registered through any pod is
# then rebuilt from its clip by any other on first use, and survives
# restarts. To use it, apply this file, add `--bank-dir-shared` to the
# container's args (each server otherwise locks its bank directory for
# itself, and a second pod on it would refuse to start), and replace the
# Deployment's `banks` volume with:
#   - name: banks
#     persistentVolumeClaim:
#       claimName: gestyle-banks
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: gestyle-banks
  labels:
    app.kubernetes.io/name: gestyle-server
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 5Gi
