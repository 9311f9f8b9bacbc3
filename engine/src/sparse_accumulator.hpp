// femrad — building one sparse row at a time (private header).
#pragma once

#include <femrad/formfactor.hpp>

#include <algorithm>
#include <cstddef>
#include <vector>

namespace femrad::detail {

// A dense accumulator with a list of the entries it touched, emptied into a sparse row
// with ascending indices. One per thread, sized to the row's full length once: adding
// and taking cost only the touched entries (form-factor rows, formfactor.cpp; Galerkin
// rows of F, assembly.cpp).
class SparseAccumulator {
  public:
    SparseAccumulator() = default;
    explicit SparseAccumulator(std::size_t n) { resize(n); }

    void resize(std::size_t n) {
        m_value.assign(n, 0.0);
        m_marked.assign(n, 0);
        m_touched.clear();
    }
    void add(int i, double v) {
        if (!m_marked[i]) {
            m_marked[i] = 1;
            m_touched.push_back(i);
        }
        m_value[i] += v;
    }
    // Moves the sums into `row` (ascending indices) and leaves the accumulator empty.
    void take(SparseRow& row) {
        // Ascending indices: for a dense row a scan of the marks is cheaper than a sort
        // (the crossover, one touched entry in 16, is a measured rule of thumb).
        if (m_touched.size() * 16 > m_marked.size()) {
            std::size_t k = 0;
            for (std::size_t i = 0; i < m_marked.size(); ++i)
                if (m_marked[i])
                    m_touched[k++] = static_cast<int>(i);
        } else {
            std::sort(m_touched.begin(), m_touched.end());
        }
        row.index.assign(m_touched.begin(), m_touched.end());
        row.value.resize(m_touched.size());
        for (std::size_t k = 0; k < m_touched.size(); ++k) {
            row.value[k] = m_value[m_touched[k]];
            m_value[m_touched[k]] = 0.0;
            m_marked[m_touched[k]] = 0;
        }
        m_touched.clear();
    }

  private:
    std::vector<double> m_value;
    std::vector<unsigned char> m_marked;
    std::vector<int> m_touched;
};

}  // namespace femrad::detail
