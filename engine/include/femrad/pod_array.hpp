// femrad — a growable array of plain values for the big matrices (K's columns and
// values).
//
// Unlike std::vector it grows by realloc, which for a large block moves the block's
// pages instead of copying them (glibc remaps them), and it never fills what it has
// not been given: a page costs memory only once a value is written to it. K is
// appended to row by row as its rows are computed (assembly.cpp), so its peak is its
// size, not twice it, and no page of it is touched twice.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <initializer_list>
#include <new>
#include <type_traits>
#include <utility>

namespace femrad {

template <typename T>
class PodArray {
    static_assert(std::is_trivially_copyable_v<T>);

  public:
    PodArray() = default;
    PodArray(std::initializer_list<T> values) { append(values.begin(), values.size()); }
    PodArray(const PodArray& other) { append(other.data(), other.size()); }
    PodArray(PodArray&& other) noexcept
        : m_data(std::exchange(other.m_data, nullptr)),
          m_size(std::exchange(other.m_size, 0)),
          m_capacity(std::exchange(other.m_capacity, 0)) {}
    PodArray& operator=(const PodArray& other) {
        if (this != &other) {
            clear();
            append(other.data(), other.size());
        }
        return *this;
    }
    PodArray& operator=(PodArray&& other) noexcept {
        if (this != &other) {
            std::free(m_data);
            m_data = std::exchange(other.m_data, nullptr);
            m_size = std::exchange(other.m_size, 0);
            m_capacity = std::exchange(other.m_capacity, 0);
        }
        return *this;
    }
    ~PodArray() { std::free(m_data); }

    std::size_t size() const { return m_size; }
    bool empty() const { return m_size == 0; }
    std::size_t capacity() const { return m_capacity; }
    T* data() { return m_data; }
    const T* data() const { return m_data; }
    T& operator[](std::size_t i) { return m_data[i]; }
    const T& operator[](std::size_t i) const { return m_data[i]; }
    T* begin() { return m_data; }
    T* end() { return m_data + m_size; }
    const T* begin() const { return m_data; }
    const T* end() const { return m_data + m_size; }

    void clear() { m_size = 0; }
    void reserve(std::size_t n) {
        if (n > m_capacity)
            reallocate(n);
    }
    // Values added by growing are zero, as std::vector's. Growth is geometric, as for
    // append: resizing row by row costs O(n) in all.
    void resize(std::size_t n) {
        if (n > m_capacity)
            grow(n);
        if (n > m_size)
            std::memset(static_cast<void*>(m_data + m_size), 0, (n - m_size) * sizeof(T));
        m_size = n;
    }
    void push_back(const T& v) {
        if (m_size == m_capacity)
            grow(m_size + 1);
        m_data[m_size++] = v;
    }
    void append(const T* first, std::size_t count) {
        if (count == 0)
            return;
        if (m_size + count > m_capacity)
            grow(m_size + count);
        std::memcpy(static_cast<void*>(m_data + m_size), first, count * sizeof(T));
        m_size += count;
    }
    // Adds `count` values left for the caller to write; returns the first.
    T* extend(std::size_t count) {
        if (m_size + count > m_capacity)
            grow(m_size + count);
        T* first = m_data + m_size;
        m_size += count;
        return first;
    }
    // Gives back the capacity beyond the size.
    void shrink_to_fit() {
        if (m_capacity > m_size)
            reallocate(m_size);
    }

    bool operator==(const PodArray& other) const {
        return m_size == other.m_size && std::equal(begin(), end(), other.begin());
    }

  private:
    // Geometric growth (×1.5): appending n values costs O(n) moves of pages.
    void grow(std::size_t at_least) {
        reallocate(std::max(at_least, m_capacity + m_capacity / 2 + 16));
    }
    void reallocate(std::size_t n) {
        if (n == 0) {
            std::free(m_data);
            m_data = nullptr;
            m_capacity = 0;
            return;
        }
        if (n > static_cast<std::size_t>(-1) / sizeof(T))
            throw std::bad_alloc();
        void* p = std::realloc(m_data, n * sizeof(T));
        if (!p)
            throw std::bad_alloc();
        m_data = static_cast<T*>(p);
        m_capacity = n;
    }

    T* m_data = nullptr;
    std::size_t m_size = 0;
    std::size_t m_capacity = 0;
};

}  // namespace femrad
